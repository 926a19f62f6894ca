// The SQLite knowledge store (store.hpp).
//
// Schema (v3; `PRAGMA user_version` holds the version, migrations below run in one transaction each):
//   meta(key PRIMARY KEY, value)            embedding_model, embedding_dim, created_utc
//   documents(id, name UNIQUE, title, format, content_hash, bytes, pages, chunks, builtin, added_utc)
//   chunks(id, document_id → documents ON DELETE CASCADE, ordinal, page_start, page_end, heading_path, text,
//          page_marks)   page_marks (v3): "offset:page offset:page …", where the text moves on to
//          another page; '' = all on page_start (so chunks stored before v3 cite their first page)
//   chunk_fts  FTS5, *external content* (content='chunks', content_rowid='id'), tokenizer
//              "porter unicode61 remove_diacritics 2"; kept in step by triggers on chunks, so the text
//              is stored once and a deleted chunk leaves no FTS row ('delete' command with old text)
//   embeddings(chunk_id PRIMARY KEY → chunks ON DELETE CASCADE, model, dim, vector BLOB of dim
//              little-endian float32)
//   chunk_facts(chunk_id → chunks ON DELETE CASCADE, material, kind, gamma_lo, gamma_hi)   (v2)
//              the fact index: the Γ_f interval each material fact of a chunk predicts
//              (fact_index.hpp). Derived data: meta 'fact_index_version' records the extractor
//              version, and a store built by another version rebuilds it when opened.
//
// Writes: every document is parsed, chunked and embedded *before* its write transaction, which then
// only inserts (or deletes its old version and inserts): the transaction is short, and an embedder
// failure or a kill during embedding cannot leave anything behind. The transaction object rolls
// back in its destructor unless committed; its destructor never throws. WAL with synchronous=NORMAL:
// a crash loses at most the last commits, never atomicity.
//
// Vector search: the embeddings are loaded once into a contiguous int8 matrix (per-row scale; a
// quarter of the float size, so 50k × 512 is 25 MB and one scan is memory-cheap), scanned with an
// SSE2 or AVX2 kernel; the best candidates are then re-scored exactly from their float BLOBs. Any
// write invalidates the cache; the next query reloads it.
#include <immintrin.h>

#include <algorithm>
#include <bit>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <queue>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <sqlite3.h>

#include "llmaterial/rag/store.hpp"
#include "fact_index.hpp"
#include "passage.hpp"
#include "text_util.hpp"

namespace llmaterial::rag {

static_assert(std::endian::native == std::endian::little, "embedding BLOBs are stored as little-endian float32");

namespace {

constexpr int k_schema_version = 3;
constexpr std::size_t k_embed_batch = 64;

struct migration {
  int version;
  const char* sql;
};

constexpr migration k_migrations[] = {
    {1, R"sql(
CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL) WITHOUT ROWID;
CREATE TABLE documents(
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL UNIQUE,
  title TEXT NOT NULL,
  format TEXT NOT NULL CHECK (format IN ('pdf', 'markdown', 'text')),
  content_hash TEXT NOT NULL,
  bytes INTEGER NOT NULL,
  pages INTEGER NOT NULL,
  chunks INTEGER NOT NULL,
  builtin INTEGER NOT NULL DEFAULT 0,
  added_utc TEXT NOT NULL);
CREATE INDEX documents_by_hash ON documents(content_hash);
CREATE TABLE chunks(
  id INTEGER PRIMARY KEY,
  document_id INTEGER NOT NULL REFERENCES documents(id) ON DELETE CASCADE,
  ordinal INTEGER NOT NULL,
  page_start INTEGER NOT NULL,
  page_end INTEGER NOT NULL,
  heading_path TEXT NOT NULL,
  text TEXT NOT NULL,
  UNIQUE (document_id, ordinal));
CREATE VIRTUAL TABLE chunk_fts USING fts5(text, content='chunks', content_rowid='id',
  tokenize='porter unicode61 remove_diacritics 2');
CREATE TRIGGER chunks_after_insert AFTER INSERT ON chunks BEGIN
  INSERT INTO chunk_fts(rowid, text) VALUES (new.id, new.text);
END;
CREATE TRIGGER chunks_after_delete AFTER DELETE ON chunks BEGIN
  INSERT INTO chunk_fts(chunk_fts, rowid, text) VALUES ('delete', old.id, old.text);
END;
CREATE TRIGGER chunks_after_update AFTER UPDATE OF text ON chunks BEGIN
  INSERT INTO chunk_fts(chunk_fts, rowid, text) VALUES ('delete', old.id, old.text);
  INSERT INTO chunk_fts(rowid, text) VALUES (new.id, new.text);
END;
CREATE TABLE embeddings(
  chunk_id INTEGER PRIMARY KEY REFERENCES chunks(id) ON DELETE CASCADE,
  model TEXT NOT NULL,
  dim INTEGER NOT NULL,
  vector BLOB NOT NULL CHECK (length(vector) = 4 * dim));
)sql"},
    {2, R"sql(
CREATE TABLE chunk_facts(
  chunk_id INTEGER NOT NULL REFERENCES chunks(id) ON DELETE CASCADE,
  material TEXT NOT NULL,
  kind TEXT NOT NULL,
  gamma_lo REAL NOT NULL,
  gamma_hi REAL NOT NULL);
CREATE INDEX chunk_facts_by_chunk ON chunk_facts(chunk_id);
)sql"},
    {3, R"sql(
ALTER TABLE chunks ADD COLUMN page_marks TEXT NOT NULL DEFAULT '';
)sql"},
};

std::string utc_now() {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

const char* hint_for(int code) {
  switch (code & 0xFF) {
    case SQLITE_FULL: return "free disk space and retry";
    case SQLITE_BUSY:
    case SQLITE_LOCKED: return "another process is writing the knowledge base; stop it or retry";
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB: return "the file is not a knowledge base or is corrupt; restore a backup, or move it away and re-ingest";
    case SQLITE_READONLY: return "the knowledge base is read-only; check file permissions";
    case SQLITE_CANTOPEN: return "check that the directory exists and is writable";
    case SQLITE_IOERR: return "an I/O error; check the disk";
    default: return "see the SQLite message";
  }
}

// ---- thin RAII over sqlite3 ---------------------------------------------------------------------

struct db_closer {
  void operator()(sqlite3* db) const noexcept { sqlite3_close_v2(db); }
};
struct stmt_finalizer {
  void operator()(sqlite3_stmt* s) const noexcept { sqlite3_finalize(s); }
};
using db_ptr = std::unique_ptr<sqlite3, db_closer>;
using stmt_ptr = std::unique_ptr<sqlite3_stmt, stmt_finalizer>;

// A borrowed cached statement, reset and unbound when the borrow ends.
class stmt {
 public:
  explicit stmt(sqlite3_stmt* s) noexcept : s_(s) {}
  stmt(stmt&& o) noexcept : s_(std::exchange(o.s_, nullptr)) {}
  stmt(const stmt&) = delete;
  stmt& operator=(const stmt&) = delete;
  stmt& operator=(stmt&&) = delete;
  ~stmt() { reset(); }
  /// Ready for the next execution (bindings cleared).
  void reset() noexcept {
    if (!s_) return;
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  stmt& bind(int i, long long v) { sqlite3_bind_int64(s_, i, v); return *this; }
  stmt& bind(int i, int v) { sqlite3_bind_int(s_, i, v); return *this; }
  stmt& bind(int i, double v) { sqlite3_bind_double(s_, i, v); return *this; }
  stmt& bind(int i, std::string_view v) { sqlite3_bind_text(s_, i, v.data(), int(v.size()), SQLITE_STATIC); return *this; }
  stmt& bind_blob(int i, const void* p, std::size_t n) { sqlite3_bind_blob(s_, i, p, int(n), SQLITE_STATIC); return *this; }
  int step() noexcept { return sqlite3_step(s_); }
  long long i64(int c) const noexcept { return sqlite3_column_int64(s_, c); }
  int i32(int c) const noexcept { return sqlite3_column_int(s_, c); }
  double f64(int c) const noexcept { return sqlite3_column_double(s_, c); }
  std::string text(int c) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s_, c));
    return p ? std::string(p, std::size_t(sqlite3_column_bytes(s_, c))) : std::string();
  }
  std::pair<const void*, std::size_t> blob(int c) const noexcept {
    const void* p = sqlite3_column_blob(s_, c);
    return {p, std::size_t(sqlite3_column_bytes(s_, c))};
  }

 private:
  sqlite3_stmt* s_;
};

// ---- int8 dot kernels ------------------------------------------------------------------------------

// Σ x[i]·q[i] for n a multiple of 16.
std::int32_t dot_i8_i16_sse2(const std::int8_t* x, const std::int16_t* q, std::size_t n) noexcept {
  __m128i acc = _mm_setzero_si128();
  const __m128i zero = _mm_setzero_si128();
  for (std::size_t i = 0; i < n; i += 16) {
    const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(x + i));
    const __m128i sign = _mm_cmpgt_epi8(zero, v);
    const __m128i lo = _mm_unpacklo_epi8(v, sign);
    const __m128i hi = _mm_unpackhi_epi8(v, sign);
    acc = _mm_add_epi32(acc, _mm_madd_epi16(lo, _mm_loadu_si128(reinterpret_cast<const __m128i*>(q + i))));
    acc = _mm_add_epi32(acc, _mm_madd_epi16(hi, _mm_loadu_si128(reinterpret_cast<const __m128i*>(q + i + 8))));
  }
  acc = _mm_add_epi32(acc, _mm_shuffle_epi32(acc, _MM_SHUFFLE(1, 0, 3, 2)));
  acc = _mm_add_epi32(acc, _mm_shuffle_epi32(acc, _MM_SHUFFLE(2, 3, 0, 1)));
  return _mm_cvtsi128_si32(acc);
}

__attribute__((target("avx2"))) void scan_avx2(const std::int8_t* m, std::size_t rows, std::size_t stride,
                                               const std::int16_t* q, std::int32_t* out) noexcept {
  for (std::size_t r = 0; r < rows; ++r) {
    const std::int8_t* x = m + r * stride;
    __m256i acc = _mm256_setzero_si256();
    for (std::size_t i = 0; i < stride; i += 16) {
      const __m256i v = _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(x + i)));
      acc = _mm256_add_epi32(acc, _mm256_madd_epi16(v, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(q + i))));
    }
    __m128i s = _mm_add_epi32(_mm256_castsi256_si128(acc), _mm256_extracti128_si256(acc, 1));
    s = _mm_add_epi32(s, _mm_shuffle_epi32(s, _MM_SHUFFLE(1, 0, 3, 2)));
    s = _mm_add_epi32(s, _mm_shuffle_epi32(s, _MM_SHUFFLE(2, 3, 0, 1)));
    out[r] = _mm_cvtsi128_si32(s);
  }
}

void scan_sse2(const std::int8_t* m, std::size_t rows, std::size_t stride, const std::int16_t* q,
               std::int32_t* out) noexcept {
  for (std::size_t r = 0; r < rows; ++r) out[r] = dot_i8_i16_sse2(m + r * stride, q, stride);
}

using scan_fn = void (*)(const std::int8_t*, std::size_t, std::size_t, const std::int16_t*, std::int32_t*) noexcept;
scan_fn pick_scan() noexcept {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") ? scan_avx2 : scan_sse2;
}

std::string describe(const std::string& model, int dim) { return model + " (dim " + std::to_string(dim) + ")"; }

constexpr const char* k_chunk_columns =
    "c.id, c.document_id, d.name, c.ordinal, c.page_start, c.page_end, c.heading_path, c.text, c.page_marks, d.format";
constexpr int k_chunk_column_count = 10;

std::string encode_page_marks(std::span<const page_mark> marks) {
  std::string s;
  for (const page_mark& m : marks) s += (s.empty() ? "" : " ") + std::to_string(m.offset) + ":" + std::to_string(m.page);
  return s;
}

// Written by encode_page_marks only; anything unreadable (or out of order) is dropped, which
// degrades a citation to the chunk's first page, never to a wrong one past the text.
std::vector<page_mark> decode_page_marks(std::string_view s, std::size_t text_size) {
  std::vector<page_mark> out;
  while (!s.empty()) {
    const std::size_t sp = s.find(' ');
    const std::string_view item = s.substr(0, sp);
    s = sp == std::string_view::npos ? std::string_view() : s.substr(sp + 1);
    const std::size_t colon = item.find(':');
    if (colon == std::string_view::npos) return {};
    unsigned long long off = 0;
    long page = 0;
    const auto r1 = std::from_chars(item.data(), item.data() + colon, off);
    const auto r2 = std::from_chars(item.data() + colon + 1, item.data() + item.size(), page);
    if (r1.ec != std::errc() || r2.ec != std::errc() || off > text_size || page < 1) return {};
    if (!out.empty() && off < out.back().offset) return {};
    out.push_back({std::uint32_t(off), int(page)});
  }
  return out;
}

stored_chunk read_chunk(const stmt& s, int first = 0) {
  stored_chunk c;
  c.id = s.i64(first);
  c.document_id = s.i64(first + 1);
  c.document = s.text(first + 2);
  c.ordinal = s.i32(first + 3);
  c.page_start = s.i32(first + 4);
  c.page_end = s.i32(first + 5);
  c.heading_path = s.text(first + 6);
  c.text = s.text(first + 7);
  c.page_marks = decode_page_marks(s.text(first + 8), c.text.size());
  c.paged = s.text(first + 9) == "pdf";
  return c;
}

constexpr const char* k_document_columns =
    "id, name, title, format, content_hash, pages, chunks, added_utc, builtin";

document_info read_document(const stmt& s) {
  document_info d;
  d.id = s.i64(0);
  d.name = s.text(1);
  d.title = s.text(2);
  d.format = s.text(3);
  d.content_hash = s.text(4);
  d.pages = s.i32(5);
  d.chunks = s.i32(6);
  d.added_utc = s.text(7);
  d.builtin = s.i32(8) != 0;
  return d;
}

}  // namespace

// ---- impl ------------------------------------------------------------------------------------------

struct knowledge_store::impl {
  std::string path;
  db_ptr db;
  std::unordered_map<const char*, stmt_ptr> statements;  // keyed by the SQL's address (static strings)
  std::optional<std::pair<std::string, int>> model;  // mirrors meta
  long long chunk_total = -1;                        // cached chunk count, -1 = unknown (reset on writes)

  // vector cache
  bool cache_valid = false;
  std::size_t stride = 0;                 // dim rounded up to 16
  std::vector<long long> ids;             // chunk id per row
  std::vector<std::int8_t> matrix;        // rows × stride
  std::vector<float> row_factor;          // scale_i / ‖x_i‖
  mutable std::vector<std::int32_t> dots; // scratch
  scan_fn scan = pick_scan();

  // fact-index cache (search_facts): spans narrower than k_narrow sorted by gamma_lo, so a query
  // visits only [lo − k_narrow, hi]; the few wide ones (containers) are always scanned.
  static constexpr float k_narrow = 0.12f;
  struct span_row {
    float lo, hi;
    std::int32_t material;  // index into fact_materials
    long long chunk;
  };
  bool facts_valid = false;
  std::vector<span_row> narrow_spans, wide_spans;
  std::vector<std::string> fact_materials;
  mutable std::vector<float> best_like;        // scratch, by chunk id
  mutable std::vector<const span_row*> best_span;
  mutable std::vector<long long> touched;
  result<void> load_facts();

  // After any write (ours or, seen through data_version, another connection's): the vector and
  // fact caches and the chunk count are stale.
  void invalidate_caches() {
    cache_valid = false;
    facts_valid = false;
    chunk_total = -1;
  }
  // (id, text) of every chunk in id order: what reindexing and the fact index are built from.
  result<std::vector<std::pair<long long, std::string>>> chunk_texts(std::string_view what) {
    std::vector<std::pair<long long, std::string>> rows;
    auto s = prepare("SELECT id, text FROM chunks ORDER BY id");
    if (!s) return tl::unexpected(s.error());
    int rc;
    while ((rc = s->step()) == SQLITE_ROW) rows.emplace_back(s->i64(0), s->text(1));
    if (rc != SQLITE_DONE) return fail_sql_u(what, rc);
    return rows;
  }

  error fail_sql(std::string_view what, int code) const {
    const char* msg = db ? sqlite3_errmsg(db.get()) : sqlite3_errstr(code);
    return error{error_kind::storage, "knowledge base '" + path + "': " + std::string(what) + " failed: " + msg +
                                          " (" + sqlite3_errstr(code) + "); " + hint_for(code)};
  }
  tl::unexpected<error> fail_sql_u(std::string_view what, int code) const { return tl::unexpected(fail_sql(what, code)); }

  result<void> exec(const char* sql, std::string_view what) {
    char* err = nullptr;
    const int rc = sqlite3_exec(db.get(), sql, nullptr, nullptr, &err);
    sqlite3_free(err);
    if (rc != SQLITE_OK) return fail_sql_u(what, rc);
    return {};
  }

  result<stmt> prepare(const char* sql) {
    auto it = statements.find(sql);
    if (it == statements.end()) {
      sqlite3_stmt* s = nullptr;
      const int rc = sqlite3_prepare_v3(db.get(), sql, -1, SQLITE_PREPARE_PERSISTENT, &s, nullptr);
      if (rc != SQLITE_OK) return fail_sql_u("preparing a statement", rc);
      it = statements.emplace(sql, stmt_ptr(s)).first;
    }
    return result<stmt>(tl::in_place, it->second.get());
  }

  result<std::optional<std::string>> meta_get(const char* key) {
    auto s = prepare("SELECT value FROM meta WHERE key = ?1");
    if (!s) return tl::unexpected(s.error());
    s->bind(1, std::string_view(key));
    const int rc = s->step();
    if (rc == SQLITE_ROW) return std::optional<std::string>(s->text(0));
    if (rc == SQLITE_DONE) return std::optional<std::string>();
    return fail_sql_u("reading meta", rc);
  }
  result<void> meta_set(const char* key, std::string_view value) {
    auto s = prepare("INSERT INTO meta(key, value) VALUES (?1, ?2) ON CONFLICT(key) DO UPDATE SET value = excluded.value");
    if (!s) return tl::unexpected(s.error());
    s->bind(1, std::string_view(key)).bind(2, value);
    if (const int rc = s->step(); rc != SQLITE_DONE) return fail_sql_u("writing meta", rc);
    return {};
  }

  result<void> load_model() {
    auto m = meta_get("embedding_model");
    if (!m) return tl::unexpected(m.error());
    auto d = meta_get("embedding_dim");
    if (!d) return tl::unexpected(d.error());
    model.reset();
    if (*m && *d) model.emplace(**m, std::atoi((*d)->c_str()));
    return {};
  }

  // Rolls back unless committed; the destructor never throws (errors of ROLLBACK are ignored: the
  // transaction is gone either way).
  class transaction {
   public:
    static result<transaction> begin(impl& s) {
      if (auto r = s.exec("BEGIN IMMEDIATE", "starting a write transaction"); !r) return tl::unexpected(r.error());
      return transaction(s);
    }
    transaction(transaction&& o) noexcept : s_(o.s_), active_(std::exchange(o.active_, false)) {}
    transaction& operator=(transaction&&) = delete;
    ~transaction() {
      if (active_) sqlite3_exec(s_->db.get(), "ROLLBACK", nullptr, nullptr, nullptr);
    }
    result<void> commit() {
      auto r = s_->exec("COMMIT", "committing");
      if (r || sqlite3_get_autocommit(s_->db.get())) active_ = false;
      return r;
    }

   private:
    explicit transaction(impl& s) : s_(&s), active_(true) {}
    impl* s_;
    bool active_;
  };

  // One read transaction around the many small statements of a search (one lock instead of one
  // per statement). Nests: only the outermost scope begins and ends it; ends never throw.
  class read_scope {
   public:
    explicit read_scope(impl& s) noexcept : s_(&s) {
      if (sqlite3_get_autocommit(s.db.get()))
        owns_ = sqlite3_exec(s.db.get(), "BEGIN", nullptr, nullptr, nullptr) == SQLITE_OK;
    }
    read_scope(const read_scope&) = delete;
    read_scope& operator=(const read_scope&) = delete;
    ~read_scope() {
      if (owns_ && !sqlite3_get_autocommit(s_->db.get())) sqlite3_exec(s_->db.get(), "COMMIT", nullptr, nullptr, nullptr);
    }

   private:
    impl* s_;
    bool owns_ = false;
  };

  // Another process (the CLI beside a daemon) may have committed since the caches were loaded:
  // SQLite's data_version changes exactly then (this connection's own writes invalidate directly).
  long long seen_data_version = -1;
  void notice_other_writers() {
    auto v = prepare("PRAGMA data_version");
    if (!v || v->step() != SQLITE_ROW) return;
    const long long now = v->i64(0);
    v->reset();
    if (seen_data_version != -1 && now != seen_data_version) {
      invalidate_caches();
      if (auto r = load_model(); !r) model.reset();  // the other writer may have reindexed
    }
    seen_data_version = now;
  }

  result<void> migrate();
  result<void> refresh_fact_index();
  result<void> insert_facts(long long chunk_id, const std::vector<detail::reflection_span>& spans);
  result<void> load_cache();
  result<void> check(const embedder& emb, std::string_view action) const;
};

result<void> knowledge_store::impl::migrate() {
  auto v = prepare("PRAGMA user_version");
  if (!v) return tl::unexpected(v.error());
  int version = 0;
  {
    const int rc = v->step();
    if (rc != SQLITE_ROW) return fail_sql_u("reading the schema version", rc);
    version = v->i32(0);
    v->reset();  // no statement may be pending while the migration transaction runs
  }
  if (version > k_schema_version)
    return fail(error_kind::storage, "knowledge base '" + path + "' has schema v" + std::to_string(version) +
                                         ", newer than this build knows (v" + std::to_string(k_schema_version) +
                                         "); upgrade LLMaterial or open another file");
  for (const migration& m : k_migrations) {
    if (m.version <= version) continue;
    auto txn = impl::transaction::begin(*this);
    if (!txn) return tl::unexpected(txn.error());
    const std::string what = "migrating the schema to v" + std::to_string(m.version);
    if (auto r = exec(m.sql, what); !r) {
      if (r.error().message.find("fts5") != std::string::npos)
        r.error().message += " (this SQLite lacks FTS5; install a build with FTS5, e.g. Debian's libsqlite3)";
      return r;
    }
    const std::string pragma = "PRAGMA user_version = " + std::to_string(m.version);
    if (auto r = exec(pragma.c_str(), "recording the schema version"); !r) return r;
    if (m.version == 1)
      if (auto r = meta_set("created_utc", utc_now()); !r) return r;
    if (auto r = txn->commit(); !r) return r;
  }
  return {};
}

result<void> knowledge_store::impl::insert_facts(long long chunk_id, const std::vector<detail::reflection_span>& spans) {
  auto ins = prepare("INSERT INTO chunk_facts(chunk_id, material, kind, gamma_lo, gamma_hi) VALUES (?1, ?2, ?3, ?4, ?5)");
  if (!ins) return tl::unexpected(ins.error());
  for (const auto& sp : spans) {
    ins->bind(1, chunk_id).bind(2, std::string_view(sp.material)).bind(3, std::string_view(sp.kind));
    ins->bind(4, sp.gamma.lo).bind(5, sp.gamma.hi);
    if (const int rc = ins->step(); rc != SQLITE_DONE) return fail_sql_u("indexing a chunk's facts", rc);
    ins->reset();
  }
  return {};
}

// The fact index is derived from the chunk texts; when this build reads facts differently from the
// one that wrote it (or the store predates it, schema v1), it is rebuilt in one transaction.
result<void> knowledge_store::impl::refresh_fact_index() {
  const std::string want = std::to_string(detail::k_fact_index_version);
  auto have = meta_get("fact_index_version");
  if (!have) return tl::unexpected(have.error());
  if (*have && **have == want) return {};
  // Read and rebuild inside one write transaction: a `kb add` committed by another process between
  // reading the chunks and deleting the facts would otherwise lose its facts for good (the version
  // would then match), and two processes would both rebuild.
  auto txn = impl::transaction::begin(*this);
  if (!txn) return tl::unexpected(txn.error());
  have = meta_get("fact_index_version");
  if (!have) return tl::unexpected(have.error());
  if (*have && **have == want) return txn->commit();  // the other process rebuilt it meanwhile
  auto rows = chunk_texts("reading chunks for the fact index");
  if (!rows) return tl::unexpected(rows.error());
  if (auto r = exec("DELETE FROM chunk_facts", "clearing the fact index"); !r) return r;
  for (const auto& [id, text] : *rows)
    if (auto r = insert_facts(id, detail::reflection_spans(text)); !r) return r;
  if (auto r = meta_set("fact_index_version", want); !r) return r;
  facts_valid = false;
  return txn->commit();
}

result<void> knowledge_store::impl::load_facts() {
  if (facts_valid) return {};
  narrow_spans.clear();
  wide_spans.clear();
  fact_materials.clear();
  std::unordered_map<std::string, std::int32_t> names;
  auto s = prepare("SELECT chunk_id, material, gamma_lo, gamma_hi FROM chunk_facts");
  if (!s) return tl::unexpected(s.error());
  int rc;
  long long max_chunk = 0;
  while ((rc = s->step()) == SQLITE_ROW) {
    span_row r;
    r.chunk = s->i64(0);
    auto [it, fresh] = names.emplace(s->text(1), std::int32_t(fact_materials.size()));
    if (fresh) fact_materials.push_back(it->first);
    r.material = it->second;
    r.lo = float(s->f64(2));
    r.hi = float(s->f64(3));
    max_chunk = std::max(max_chunk, r.chunk);
    (r.hi - r.lo <= k_narrow ? narrow_spans : wide_spans).push_back(r);
  }
  if (rc != SQLITE_DONE) return fail_sql_u("loading the fact index", rc);
  std::sort(narrow_spans.begin(), narrow_spans.end(), [](const span_row& a, const span_row& b) { return a.lo < b.lo; });
  best_like.assign(std::size_t(max_chunk) + 1, -1.0f);
  best_span.assign(std::size_t(max_chunk) + 1, nullptr);
  facts_valid = true;
  return {};
}

result<void> knowledge_store::impl::check(const embedder& emb, std::string_view action) const {
  if (!model) return {};
  const std::string want = emb.model();
  const int dim = emb.dimension();
  if (model->first == want && model->second == dim) return {};
  return fail(error_kind::mismatch, "knowledge base '" + path + "' embeds with " + describe(model->first, model->second) +
                                        " but " + std::string(action) + " uses " + describe(want, dim) +
                                        ": run `llmaterial kb reindex` to re-embed it with " + want +
                                        ", or configure " + model->first + " again");
}

result<void> knowledge_store::impl::load_cache() {
  if (cache_valid) return {};
  ids.clear();
  matrix.clear();
  row_factor.clear();
  if (!model) {
    cache_valid = true;
    return {};
  }
  const std::size_t dim = std::size_t(model->second);
  stride = (dim + 15) / 16 * 16;
  auto count = prepare("SELECT count(*) FROM embeddings");
  if (!count) return tl::unexpected(count.error());
  if (count->step() == SQLITE_ROW) {
    const auto n = std::size_t(count->i64(0));
    ids.reserve(n);
    matrix.reserve(n * stride);
    row_factor.reserve(n);
  }
  auto s = prepare("SELECT chunk_id, dim, vector FROM embeddings ORDER BY chunk_id");
  if (!s) return tl::unexpected(s.error());
  std::vector<float> v(dim);
  int rc;
  while ((rc = s->step()) == SQLITE_ROW) {
    if (std::size_t(s->i32(1)) != dim) continue;  // cannot happen: add_document and reindex keep one model
    const auto [p, n] = s->blob(2);
    if (n != dim * sizeof(float)) continue;
    std::memcpy(v.data(), p, n);
    float maxabs = 0;
    double norm2 = 0;
    for (float x : v) {
      maxabs = std::max(maxabs, std::fabs(x));
      norm2 += double(x) * x;
    }
    ids.push_back(s->i64(0));
    const std::size_t base = matrix.size();
    matrix.resize(base + stride, 0);
    if (maxabs == 0 || !std::isfinite(maxabs)) {
      row_factor.push_back(0);
      continue;
    }
    const float scale = maxabs / 127.0f;
    for (std::size_t i = 0; i < dim; ++i) matrix[base + i] = std::int8_t(std::lrint(v[i] / scale));
    row_factor.push_back(float(scale / std::sqrt(norm2)));
  }
  if (rc != SQLITE_DONE) return fail_sql_u("loading embeddings", rc);
  dots.resize(ids.size());
  cache_valid = true;
  return {};
}

// ---- knowledge_store ---------------------------------------------------------------------------------

knowledge_store::knowledge_store(std::unique_ptr<impl> p) : impl_(std::move(p)) {}
knowledge_store::knowledge_store(knowledge_store&&) noexcept = default;
knowledge_store& knowledge_store::operator=(knowledge_store&&) noexcept = default;
knowledge_store::~knowledge_store() {
  if (impl_) impl_->statements.clear();  // finalise statements before the connection closes
}

result<knowledge_store> knowledge_store::open(const std::string& path) {
  auto p = std::make_unique<impl>();
  p->path = path;
  sqlite3* raw = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &raw, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                                 nullptr);
  p->db.reset(raw);
  if (rc != SQLITE_OK) return p->fail_sql_u("opening", rc);
  sqlite3_extended_result_codes(raw, 1);
  sqlite3_busy_timeout(raw, 5000);
  // journal_mode is the first statement that reads the file: a non-database fails here.
  {
    auto jm = p->prepare("PRAGMA journal_mode = WAL");
    if (!jm) return tl::unexpected(jm.error());
    const int r = jm->step();
    if (r != SQLITE_ROW) return p->fail_sql_u("switching to WAL mode", r);
  }
  // mmap and a 32 MB page cache: queries touch many pages (FTS doclists, BLOBs) and would otherwise
  // pay a pread() each.
  if (auto r = p->exec("PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON; PRAGMA mmap_size = 1073741824;"
                       " PRAGMA cache_size = -32768; PRAGMA temp_store = MEMORY;",
                       "setting pragmas");
      !r)
    return tl::unexpected(r.error());
  if (auto r = p->migrate(); !r) return tl::unexpected(r.error());
  if (auto r = p->refresh_fact_index(); !r) return tl::unexpected(r.error());
  if (auto r = p->load_model(); !r) return tl::unexpected(r.error());
  return knowledge_store(std::move(p));
}

std::optional<std::pair<std::string, int>> knowledge_store::embedding_model() const { return impl_->model; }

result<void> knowledge_store::check_embedder(const embedder& emb) const {
  impl_->notice_other_writers();  // another process may have reindexed with another model
  return impl_->check(emb, "this embedder");
}

long long knowledge_store::chunk_count() const {
  auto s = impl_->prepare("SELECT count(*) FROM chunks");
  if (!s || s->step() != SQLITE_ROW) return 0;
  return s->i64(0);
}

result<std::vector<document_info>> knowledge_store::list_documents() const {
  static const std::string sql = std::string("SELECT ") + k_document_columns + " FROM documents ORDER BY id";
  auto s = impl_->prepare(sql.c_str());
  if (!s) return tl::unexpected(s.error());
  std::vector<document_info> out;
  int rc;
  while ((rc = s->step()) == SQLITE_ROW) out.push_back(read_document(*s));
  if (rc != SQLITE_DONE) return impl_->fail_sql_u("listing documents", rc);
  return out;
}

result<std::optional<document_info>> knowledge_store::find_document(const std::string& name) const {
  static const std::string sql = std::string("SELECT ") + k_document_columns + " FROM documents WHERE name = ?1";
  auto s = impl_->prepare(sql.c_str());
  if (!s) return tl::unexpected(s.error());
  s->bind(1, std::string_view(name));
  const int rc = s->step();
  if (rc == SQLITE_ROW) return std::optional<document_info>(read_document(*s));
  if (rc == SQLITE_DONE) return std::optional<document_info>();
  return impl_->fail_sql_u("finding a document", rc);
}

result<stored_chunk> knowledge_store::get_chunk(long long id) const {
  static const std::string sql = std::string("SELECT ") + k_chunk_columns +
                                 " FROM chunks c JOIN documents d ON d.id = c.document_id WHERE c.id = ?1";
  auto s = impl_->prepare(sql.c_str());
  if (!s) return tl::unexpected(s.error());
  s->bind(1, id);
  const int rc = s->step();
  if (rc == SQLITE_ROW) return read_chunk(*s);
  if (rc == SQLITE_DONE)
    return fail(error_kind::not_found, "knowledge base '" + impl_->path + "': no chunk with id " + std::to_string(id) +
                                           " (the document may have been replaced or removed; search again)");
  return impl_->fail_sql_u("reading a chunk", rc);
}

result<void> knowledge_store::remove_document(long long id) {
  auto txn = impl::transaction::begin(*impl_);
  if (!txn) return tl::unexpected(txn.error());
  auto s = impl_->prepare("DELETE FROM documents WHERE id = ?1");
  if (!s) return tl::unexpected(s.error());
  s->bind(1, id);
  if (const int rc = s->step(); rc != SQLITE_DONE) return impl_->fail_sql_u("removing a document", rc);
  if (sqlite3_changes(impl_->db.get()) == 0)
    return fail(error_kind::not_found, "knowledge base '" + impl_->path + "': no document with id " +
                                           std::to_string(id) + " (list the documents to see their ids)");
  if (auto r = txn->commit(); !r) return r;
  impl_->invalidate_caches();
  return {};
}

namespace {

result<std::vector<std::vector<float>>> embed_all(embedder& emb, const std::vector<std::string>& texts,
                                                  std::string_view what, const ingest_progress& progress = {}) {
  std::vector<std::vector<float>> out;
  out.reserve(texts.size());
  const int dim = emb.dimension();
  for (std::size_t b = 0; b < texts.size(); b += k_embed_batch) {
    const std::size_t n = std::min(k_embed_batch, texts.size() - b);
    auto batch = emb.embed(std::span<const std::string>(texts.data() + b, n));
    if (!batch) {
      error e = batch.error();
      e.message = std::string(what) + ": embedding chunks " + std::to_string(b) + "–" + std::to_string(b + n - 1) +
                  " with " + emb.model() + " failed: " + e.message;
      return tl::unexpected(std::move(e));
    }
    if (batch->size() != n)
      return fail(error_kind::backend, std::string(what) + ": embedder " + emb.model() + " returned " +
                                           std::to_string(batch->size()) + " vectors for " + std::to_string(n) + " texts");
    if (progress) progress("embedding", b + n, texts.size());
    for (std::size_t i = 0; i < n; ++i) {
      auto& v = (*batch)[i];
      if (int(v.size()) != dim)
        return fail(error_kind::backend, std::string(what) + ": embedder " + emb.model() + " returned " +
                                             std::to_string(v.size()) + " values for chunk " + std::to_string(b + i) +
                                             ", but declares dimension " + std::to_string(dim));
      for (float x : v)
        if (!std::isfinite(x))
          return fail(error_kind::backend, std::string(what) + ": embedder " + emb.model() +
                                               " returned a non-finite value for chunk " + std::to_string(b + i));
      out.push_back(std::move(v));
    }
  }
  return out;
}

}  // namespace

result<ingest_report> knowledge_store::add_document(std::span<const std::byte> bytes, const std::string& name,
                                                    embedder& emb, bool builtin, const chunk_options& options,
                                                    const ingest_progress& progress) {
  impl& m = *impl_;
  if (name.empty()) return fail(error_kind::invalid_argument, "add_document: the document needs a name (its file name)");
  if (auto r = m.check(emb, "ingesting '" + name + "'"); !r) return tl::unexpected(r.error());
  if (progress) progress("parsing", 0, 0);
  auto parsed = parse_document(bytes, name);
  if (!parsed) return tl::unexpected(parsed.error());

  ingest_report report;
  report.warnings = parsed->warnings;
  auto existing = find_document(name);
  if (!existing) return tl::unexpected(existing.error());
  if (*existing && (*existing)->content_hash == parsed->content_hash) {
    report.document = **existing;
    report.result = ingest_report::outcome::unchanged;
    return report;
  }
  {  // the same bytes under another name: a duplicate, not a new document
    static const std::string sql = std::string("SELECT ") + k_document_columns +
                                   " FROM documents WHERE content_hash = ?1 AND name <> ?2 LIMIT 1";
    auto s = m.prepare(sql.c_str());
    if (!s) return tl::unexpected(s.error());
    s->bind(1, std::string_view(parsed->content_hash)).bind(2, std::string_view(name));
    const int rc = s->step();
    if (rc == SQLITE_ROW) {
      report.document = read_document(*s);
      report.result = ingest_report::outcome::unchanged;
      report.warnings.push_back("'" + name + "' has the same content as the stored '" + report.document.name +
                                "'; not added again");
      return report;
    }
    if (rc != SQLITE_DONE) return m.fail_sql_u("looking up the content hash", rc);
  }

  if (progress) progress("chunking", 0, 0);
  const std::vector<chunk> chunks = chunk_document(*parsed, options);
  if (chunks.empty())
    return fail(error_kind::no_text, "'" + name + "': no text left to index after chunking (headings or markup only?)");
  std::vector<std::string> texts;
  texts.reserve(chunks.size());
  for (const chunk& c : chunks) texts.push_back(c.text);
  if (progress) progress("embedding", 0, texts.size());
  auto vectors = embed_all(emb, texts, "ingesting '" + name + "'", progress);
  if (!vectors) return tl::unexpected(vectors.error());
  std::vector<std::vector<detail::reflection_span>> spans;
  spans.reserve(texts.size());
  for (const std::string& t : texts) spans.push_back(detail::reflection_spans(t));

  // Everything is ready: one short write transaction.
  if (progress) progress("indexing", texts.size(), texts.size());
  auto txn = impl::transaction::begin(m);
  if (!txn) return tl::unexpected(txn.error());
  const std::string model = emb.model();
  const int dim = emb.dimension();
  if (*existing) {
    auto del = m.prepare("DELETE FROM documents WHERE id = ?1");  // cascades to chunks (→ FTS) and embeddings
    if (!del) return tl::unexpected(del.error());
    del->bind(1, (*existing)->id);
    if (const int rc = del->step(); rc != SQLITE_DONE) return m.fail_sql_u("removing the old version", rc);
  }
  document_info info;
  info.name = name;
  info.title = parsed->title;
  info.format = to_string(parsed->format);
  info.content_hash = parsed->content_hash;
  info.pages = parsed->page_count;
  info.chunks = int(chunks.size());
  info.added_utc = utc_now();
  info.builtin = builtin;
  {
    auto ins = m.prepare(
        "INSERT INTO documents(id, name, title, format, content_hash, bytes, pages, chunks, builtin, added_utc) "
        "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)");
    if (!ins) return tl::unexpected(ins.error());
    if (*existing) ins->bind(1, (*existing)->id);  // a replaced document keeps its id
    ins->bind(2, std::string_view(info.name)).bind(3, std::string_view(info.title)).bind(4, std::string_view(info.format));
    ins->bind(5, std::string_view(info.content_hash)).bind(6, (long long)bytes.size()).bind(7, info.pages);
    ins->bind(8, info.chunks).bind(9, builtin ? 1 : 0).bind(10, std::string_view(info.added_utc));
    if (const int rc = ins->step(); rc != SQLITE_DONE) return m.fail_sql_u("inserting the document", rc);
    info.id = sqlite3_last_insert_rowid(m.db.get());
  }
  auto ins_chunk = m.prepare(
      "INSERT INTO chunks(document_id, ordinal, page_start, page_end, heading_path, text, page_marks) "
      "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)");
  if (!ins_chunk) return tl::unexpected(ins_chunk.error());
  auto ins_emb = m.prepare("INSERT INTO embeddings(chunk_id, model, dim, vector) VALUES (?1, ?2, ?3, ?4)");
  if (!ins_emb) return tl::unexpected(ins_emb.error());
  for (std::size_t i = 0; i < chunks.size(); ++i) {
    const chunk& c = chunks[i];
    ins_chunk->bind(1, info.id).bind(2, c.ordinal).bind(3, c.page_start).bind(4, c.page_end);
    const std::string marks = encode_page_marks(c.page_marks);
    ins_chunk->bind(5, std::string_view(c.heading_path)).bind(6, std::string_view(c.text)).bind(7, std::string_view(marks));
    if (const int rc = ins_chunk->step(); rc != SQLITE_DONE) return m.fail_sql_u("inserting a chunk", rc);
    const long long chunk_id = sqlite3_last_insert_rowid(m.db.get());
    ins_chunk->reset();
    const auto& v = (*vectors)[i];
    ins_emb->bind(1, chunk_id).bind(2, std::string_view(model)).bind(3, dim).bind_blob(4, v.data(), v.size() * sizeof(float));
    if (const int rc = ins_emb->step(); rc != SQLITE_DONE) return m.fail_sql_u("inserting an embedding", rc);
    ins_emb->reset();
    if (auto r = m.insert_facts(chunk_id, spans[i]); !r) return tl::unexpected(r.error());
  }
  if (!m.model) {
    if (auto r = m.meta_set("embedding_model", model); !r) return tl::unexpected(r.error());
    if (auto r = m.meta_set("embedding_dim", std::to_string(dim)); !r) return tl::unexpected(r.error());
  }
  if (auto r = txn->commit(); !r) return tl::unexpected(r.error());
  m.invalidate_caches();
  if (!m.model) m.model.emplace(model, dim);
  report.document = std::move(info);
  report.result = *existing ? ingest_report::outcome::replaced : ingest_report::outcome::added;
  return report;
}

result<int> knowledge_store::reindex(embedder& emb) {
  impl& m = *impl_;
  auto rows = m.chunk_texts("reading chunks to reindex");
  if (!rows) return tl::unexpected(rows.error());
  std::vector<long long> ids;
  std::vector<std::string> texts;
  ids.reserve(rows->size());
  texts.reserve(rows->size());
  for (auto& [id, text] : *rows) {
    ids.push_back(id);
    texts.push_back(std::move(text));
  }
  rows->clear();
  // Embedding runs inside the transaction, batch by batch, so memory stays bounded by one batch of
  // vectors; a failure (or a kill) rolls back to the old, consistent embeddings.
  auto txn = impl::transaction::begin(m);
  if (!txn) return tl::unexpected(txn.error());
  if (auto r = m.exec("DELETE FROM embeddings", "clearing embeddings"); !r) return tl::unexpected(r.error());
  const std::string model = emb.model();
  const int dim = emb.dimension();
  for (std::size_t b = 0; b < texts.size(); b += k_embed_batch) {
    const std::size_t n = std::min(k_embed_batch, texts.size() - b);
    std::vector<std::string> batch_texts(std::make_move_iterator(texts.begin() + std::ptrdiff_t(b)),
                                         std::make_move_iterator(texts.begin() + std::ptrdiff_t(b + n)));
    auto vectors = embed_all(emb, batch_texts, "reindexing");
    if (!vectors) return tl::unexpected(vectors.error());
    auto ins = m.prepare("INSERT INTO embeddings(chunk_id, model, dim, vector) VALUES (?1, ?2, ?3, ?4)");
    if (!ins) return tl::unexpected(ins.error());
    for (std::size_t i = 0; i < n; ++i) {
      const auto& v = (*vectors)[i];
      ins->bind(1, ids[b + i]).bind(2, std::string_view(model)).bind(3, dim).bind_blob(4, v.data(), v.size() * sizeof(float));
      if (const int rc = ins->step(); rc != SQLITE_DONE) return m.fail_sql_u("writing an embedding", rc);
      ins->reset();
    }
  }
  if (auto r = m.meta_set("embedding_model", model); !r) return tl::unexpected(r.error());
  if (auto r = m.meta_set("embedding_dim", std::to_string(dim)); !r) return tl::unexpected(r.error());
  if (auto r = txn->commit(); !r) return tl::unexpected(r.error());
  m.invalidate_caches();
  m.model.emplace(model, dim);
  return int(ids.size());
}

namespace {

// Rows FTS5 may rank per query. bm25() costs about a microsecond per matching row, so an OR query
// of terms that nearly every chunk contains ("permittivity", "GHz", "60") would cost ~50 ms at 50k
// chunks; see search_bm25 in store.hpp for how the budget is kept.
constexpr long long k_bm25_budget = 4000;

std::string quote(std::string_view w) {
  // words hold letters, digits and decimal separators only: no quote to escape
  return "\"" + std::string(w) + "\"";
}

// User text → the words of an FTS5 query that cannot be a syntax error (each is double-quoted, so
// AND, NEAR, *, ^, :, - and quotes are plain text, and OR-ed); stop words dropped unless nothing
// else remains; at most 64. The views point into `buf`.
std::vector<std::string_view> fts_words(const std::string& query, std::string& buf) {
  std::vector<std::pair<std::uint32_t, std::uint32_t>> spans;
  detail::tokenize_lower(query, buf, spans);
  std::vector<std::string_view> words, stops;
  for (auto [b, n] : spans) {
    const std::string_view w(buf.data() + b, n);
    auto& list = detail::is_stop_word(w) ? stops : words;
    if (std::find(list.begin(), list.end(), w) == list.end()) list.push_back(w);
  }
  if (words.empty()) words = stops;
  if (words.size() > 64) words.resize(64);
  return words;
}

std::string or_query(std::span<const std::string_view> words) {
  std::string q;
  for (std::string_view w : words) {
    if (!q.empty()) q += " OR ";
    q += quote(w);
  }
  return q;
}

}  // namespace

result<std::vector<hit>> knowledge_store::search_bm25(const std::string& query, int k) const {
  if (k <= 0) return fail(error_kind::invalid_argument, "search_bm25: k must be at least 1 (got " + std::to_string(k) + ")");
  impl& m = *impl_;
  const impl::read_scope scope(m);
  m.notice_other_writers();  // the chunk count that sizes the BM25 budget
  std::string buf;
  std::vector<std::string_view> words = fts_words(query, buf);
  std::vector<hit> out;
  if (words.empty()) return out;

  if (m.chunk_total < 0) m.chunk_total = chunk_count();
  if (m.chunk_total > k_bm25_budget) {
    // Keep the most selective terms whose doclists fit the budget together (document frequencies
    // probed with a capped count, so a probe costs at most a budget's worth of rowids). Decimal
    // numbers ("5.6" is the phrase "5 6" to FTS5) are left to the vector side on large stores.
    auto probe = m.prepare("SELECT count(*) FROM (SELECT 1 FROM chunk_fts WHERE chunk_fts MATCH ?1 LIMIT ?2)");
    if (!probe) return tl::unexpected(probe.error());
    std::vector<std::pair<long long, std::string_view>> df;
    for (std::string_view w : words) {
      if (w.find_first_of(".,") != std::string_view::npos && words.size() > 1) continue;
      const std::string q = quote(w);
      probe->bind(1, std::string_view(q)).bind(2, k_bm25_budget + 1);
      const int rc = probe->step();
      if (rc != SQLITE_ROW) return m.fail_sql_u("full-text search", rc);
      const long long n = probe->i64(0);
      probe->reset();
      if (n > 0) df.emplace_back(n, w);
    }
    if (df.empty()) return out;
    std::sort(df.begin(), df.end());
    std::vector<std::string_view> kept;
    long long total = 0;
    for (const auto& [n, w] : df) {
      if (!kept.empty() && total + n > k_bm25_budget) break;
      kept.push_back(w);
      total += n;
    }
    words = std::move(kept);
  }
  const std::string q = or_query(words);
  // The inner LIMIT caps the rows bm25() is computed for (only reached when even the rarest term
  // matches more than the budget: then its first matches by chunk id are ranked).
  static const std::string sql =
      std::string("SELECT ") + k_chunk_columns +
      ", f.score FROM (SELECT id, score FROM (SELECT rowid AS id, bm25(chunk_fts) AS score FROM chunk_fts"
      " WHERE chunk_fts MATCH ?1 LIMIT ?3) ORDER BY score, id LIMIT ?2) AS f"
      " JOIN chunks c ON c.id = f.id JOIN documents d ON d.id = c.document_id ORDER BY f.score, c.id";
  auto s = m.prepare(sql.c_str());
  if (!s) return tl::unexpected(s.error());
  s->bind(1, std::string_view(q)).bind(2, k).bind(3, k_bm25_budget);
  int rc;
  while ((rc = s->step()) == SQLITE_ROW) {
    hit h;
    h.chunk = read_chunk(*s);
    h.bm25 = s->f64(k_chunk_column_count);
    h.bm25_rank = int(out.size()) + 1;
    h.score = -*h.bm25;
    out.push_back(std::move(h));
  }
  if (rc != SQLITE_DONE) return m.fail_sql_u("full-text search", rc);
  return out;
}

result<void> knowledge_store::mark_passages(const std::string& query, std::span<hit> hits, std::size_t width) const {
  impl& m = *impl_;
  const impl::read_scope scope(m);
  std::string buf;
  const std::vector<std::string_view> words = fts_words(query, buf);
  const std::string q = or_query(words);
  // highlight() re-tokenises only the one row the rowid names: a few microseconds a hit. Every
  // term is kept (the BM25 budget is about ranking many rows, not marking one).
  static const std::string sql = std::string("SELECT highlight(chunk_fts, 0, char(") + std::to_string(int(detail::k_mark_open)) +
                                 "), char(" + std::to_string(int(detail::k_mark_close)) +
                                 ")) FROM chunk_fts WHERE chunk_fts MATCH ?1 AND rowid = ?2";
  for (hit& h : hits) {
    std::string marked;
    if (!q.empty()) {
      auto s = m.prepare(sql.c_str());
      if (!s) return tl::unexpected(s.error());
      s->bind(1, std::string_view(q)).bind(2, h.chunk.id);
      const int rc = s->step();
      if (rc == SQLITE_ROW) marked = s->text(0);
      s->reset();
      if (rc != SQLITE_ROW && rc != SQLITE_DONE) return m.fail_sql_u("marking the matched passage", rc);
    }
    h.passage = detail::passage_of(h.chunk, marked, width);
  }
  return {};
}

result<std::vector<hit>> knowledge_store::search_vector(std::span<const float> query_vector, int k) const {
  if (k <= 0) return fail(error_kind::invalid_argument, "search_vector: k must be at least 1 (got " + std::to_string(k) + ")");
  impl& m = *impl_;
  const impl::read_scope scope(m);
  m.notice_other_writers();
  std::vector<hit> out;
  if (!m.model) return out;
  const std::size_t dim = std::size_t(m.model->second);
  if (query_vector.size() != dim)
    return fail(error_kind::mismatch, "knowledge base '" + m.path + "' embeds with " + describe(m.model->first, m.model->second) +
                                          " but the query vector has " + std::to_string(query_vector.size()) +
                                          " values: embed the query with " + m.model->first + ", or reindex");
  if (auto r = m.load_cache(); !r) return tl::unexpected(r.error());
  const std::size_t rows = m.ids.size();
  if (rows == 0) return out;

  double qn2 = 0;
  float qmax = 0;
  for (float x : query_vector) {
    if (!std::isfinite(x)) return fail(error_kind::invalid_argument, "search_vector: the query vector has a non-finite value");
    qn2 += double(x) * x;
    qmax = std::max(qmax, std::fabs(x));
  }
  if (qn2 == 0) return out;  // no words: no direction to compare with
  // int16 query, scaled so Σ|q·x| ≤ 127·dim·qscale stays below 2^30 (no int32 overflow in madd).
  const double q_limit = std::min(32767.0, double(1 << 30) / (127.0 * double(m.stride)));
  const float qscale = float(qmax / q_limit);
  thread_local std::vector<std::int16_t> q16;
  q16.assign(m.stride, 0);
  for (std::size_t i = 0; i < dim; ++i) q16[i] = std::int16_t(std::lrint(query_vector[i] / qscale));
  m.scan(m.matrix.data(), rows, m.stride, q16.data(), m.dots.data());

  // Candidates by the approximate cosine, then exact re-scoring from the float BLOBs.
  const std::size_t want = std::min(rows, std::size_t(k) * 2 + 32);
  using cand = std::pair<float, std::size_t>;  // (approx score, row)
  std::priority_queue<cand, std::vector<cand>, std::greater<>> best;  // min-heap of the best `want`
  for (std::size_t r = 0; r < rows; ++r) {
    const float sc = float(m.dots[r]) * m.row_factor[r];
    if (best.size() < want) best.emplace(sc, r);
    else if (sc > best.top().first) {
      best.pop();
      best.emplace(sc, r);
    }
  }
  const double qnorm = std::sqrt(qn2);
  std::vector<std::pair<double, long long>> exact;
  exact.reserve(best.size());
  auto vs = m.prepare("SELECT vector FROM embeddings WHERE chunk_id = ?1");
  if (!vs) return tl::unexpected(vs.error());
  std::vector<float> v(dim);
  while (!best.empty()) {
    const long long id = m.ids[best.top().second];
    best.pop();
    vs->bind(1, id);
    const int rc = vs->step();
    if (rc != SQLITE_ROW) return m.fail_sql_u("reading an embedding", rc);
    const auto [p, n] = vs->blob(0);
    const bool ok = n == dim * sizeof(float);
    if (ok) std::memcpy(v.data(), p, n);
    vs->reset();
    if (!ok) continue;
    double dot = 0, n2 = 0;
    for (std::size_t i = 0; i < dim; ++i) {
      dot += double(v[i]) * query_vector[i];
      n2 += double(v[i]) * v[i];
    }
    exact.emplace_back(n2 > 0 ? dot / (std::sqrt(n2) * qnorm) : 0.0, id);
  }
  std::sort(exact.begin(), exact.end(), [](const auto& a, const auto& b) {
    return a.first != b.first ? a.first > b.first : a.second < b.second;
  });
  if (exact.size() > std::size_t(k)) exact.resize(std::size_t(k));
  for (const auto& [cosine, id] : exact) {
    auto c = get_chunk(id);
    if (!c) return tl::unexpected(c.error());
    hit h;
    h.chunk = std::move(*c);
    h.cosine = cosine;
    h.vector_rank = int(out.size()) + 1;
    h.score = cosine;
    out.push_back(std::move(h));
  }
  return out;
}

result<std::vector<hit>> knowledge_store::search_facts(const reflection_target& target, int k) const {
  if (k <= 0) return fail(error_kind::invalid_argument, "search_facts: k must be at least 1 (got " + std::to_string(k) + ")");
  if (!std::isfinite(target.value) || !(target.sigma_lo > 0) || !(target.sigma_hi > 0) || !std::isfinite(target.sigma_lo) ||
      !std::isfinite(target.sigma_hi))
    return fail(error_kind::invalid_argument, "search_facts: the target needs a finite value and positive, finite sigmas");
  impl& m = *impl_;
  const impl::read_scope scope(m);
  m.notice_other_writers();
  if (auto r = m.load_facts(); !r) return tl::unexpected(r.error());
  const double z = reflection_target::z_tolerance;
  const double a = target.value - z * target.sigma_lo, b = target.value + z * target.sigma_hi;
  const detail::split_normal meas{target.value, target.sigma_lo, target.sigma_hi};
  // Each chunk keeps its best span; `touched` lists the chunks seen, to reset the scratch after.
  m.touched.clear();
  auto visit = [&](const impl::span_row& r) {
    if (r.hi < a || r.lo > b) return;
    const double like = meas.interval_likelihood(r.lo, r.hi);
    float& best = m.best_like[std::size_t(r.chunk)];
    if (best < 0) m.touched.push_back(r.chunk);
    if (float(like) > best) {
      best = float(like);
      m.best_span[std::size_t(r.chunk)] = &r;
    }
  };
  auto first = std::lower_bound(m.narrow_spans.begin(), m.narrow_spans.end(), float(a) - impl::k_narrow,
                                [](const impl::span_row& r, float v) { return r.lo < v; });
  for (auto it = first; it != m.narrow_spans.end() && it->lo <= b; ++it) visit(*it);
  for (const auto& r : m.wide_spans) visit(r);

  auto better = [&](long long x, long long y) {
    const float lx = m.best_like[std::size_t(x)], ly = m.best_like[std::size_t(y)];
    return lx != ly ? lx > ly : x < y;
  };
  const std::size_t n = std::min(m.touched.size(), std::size_t(k));
  std::partial_sort(m.touched.begin(), m.touched.begin() + std::ptrdiff_t(n), m.touched.end(), better);
  std::vector<hit> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const long long id = m.touched[i];
    auto c = get_chunk(id);
    if (!c) return tl::unexpected(c.error());
    hit h;
    h.chunk = std::move(*c);
    h.fact_rank = int(out.size()) + 1;
    const impl::span_row& r = *m.best_span[std::size_t(id)];
    h.fact_material = m.fact_materials[std::size_t(r.material)];
    h.fact_distance = meas.interval_z(r.lo, r.hi);
    h.score = m.best_like[std::size_t(id)];
    out.push_back(std::move(h));
  }
  // Reset the scratch for the next query.
  for (long long id : m.touched) {
    m.best_like[std::size_t(id)] = -1.0f;
    m.best_span[std::size_t(id)] = nullptr;
  }
  return out;
}

}  // namespace llmaterial::rag
