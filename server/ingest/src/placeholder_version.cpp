// Kept so the library always has a translation unit while its sources arrive one by one.
namespace llmaterial::ingest {
int ingest_abi_version() { return 1; }
}  // namespace llmaterial::ingest
