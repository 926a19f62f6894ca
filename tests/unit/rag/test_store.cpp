// knowledge_store: schema, WAL, provenance, re-upload behaviour, crash safety (failing embedder,
// a process killed mid-ingest and mid-reindex), model/dimension mismatch and reindex.
#include <gtest/gtest.h>

#include <cmath>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <string>

#include "../../../rag/src/fact_index.hpp"
#include "llmaterial/rag/store.hpp"
#include "pdf_writer.hpp"

using namespace llmaterial::rag;
namespace fs = std::filesystem;

namespace {

std::span<const std::byte> bytes_of(const std::string& s) {
  return {reinterpret_cast<const std::byte*>(s.data()), s.size()};
}

// Delegates to the builtin embedder; fails (or kills the process) on the n-th embed() call.
class faulty_embedder final : public embedder {
 public:
  enum class mode { fail, kill };
  faulty_embedder(int fail_on_call, mode m = mode::fail, int dim = 512, std::string name = {})
      : inner_(make_builtin_embedder(dim)), fail_on_(fail_on_call), mode_(m), name_(std::move(name)) {}
  std::string model() const override { return name_.empty() ? inner_->model() : name_; }
  int dimension() const override { return inner_->dimension(); }
  result<std::vector<std::vector<float>>> embed(std::span<const std::string> texts) override {
    if (++calls == fail_on_) {
      if (mode_ == mode::kill) ::raise(SIGKILL);
      return fail(error_kind::backend, "test embedder: simulated outage on call " + std::to_string(calls));
    }
    return inner_->embed(texts);
  }
  int calls = 0;

 private:
  std::unique_ptr<embedder> inner_;
  int fail_on_;
  mode mode_;
  std::string name_;
};

class temp_dir {
 public:
  temp_dir() {
    std::string tmpl = (fs::temp_directory_path() / "llmaterial-rag-XXXXXX").string();
    path_ = ::mkdtemp(tmpl.data());
  }
  ~temp_dir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (fs::path(path_) / name).string(); }

 private:
  std::string path_;
};

// Raw SQL against a store file (for checks the public API deliberately cannot make).
long long scalar(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  long long v = -1;
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr) == SQLITE_OK && sqlite3_step(s) == SQLITE_ROW)
    v = sqlite3_column_int64(s, 0);
  else
    ADD_FAILURE() << sql << ": " << sqlite3_errmsg(db);
  sqlite3_finalize(s);
  sqlite3_close(db);
  return v;
}
std::string text_scalar(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr);
  sqlite3_stmt* s = nullptr;
  std::string v;
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr) == SQLITE_OK && sqlite3_step(s) == SQLITE_ROW &&
      sqlite3_column_text(s, 0))
    v = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
  sqlite3_finalize(s);
  sqlite3_close(db);
  return v;
}

// A Markdown document of `sections` sections × `paragraphs` paragraphs mentioning `word`.
std::string long_markdown(const std::string& word, int sections, int paragraphs) {
  std::string s = "# " + word + " notes\n\n";
  for (int i = 0; i < sections; ++i) {
    s += "## Part " + std::to_string(i) + "\n\n";
    for (int p = 0; p < paragraphs; ++p)
      s += "The " + word + " sample " + std::to_string(i * 100 + p) + " was measured at 60 GHz with a permittivity of " +
           std::to_string(2 + (p % 5)) + ". It reflects little.\n\n";
  }
  return s;
}

// Checks the store file has no chunk, FTS entry or embedding without its parent.
void expect_no_orphans(const std::string& path) {
  EXPECT_EQ(scalar(path, "SELECT count(*) FROM chunks WHERE document_id NOT IN (SELECT id FROM documents)"), 0);
  EXPECT_EQ(scalar(path, "SELECT count(*) FROM embeddings WHERE chunk_id NOT IN (SELECT id FROM chunks)"), 0);
  EXPECT_EQ(scalar(path, "SELECT count(*) FROM chunks WHERE id NOT IN (SELECT chunk_id FROM embeddings)"), 0);
  EXPECT_EQ(scalar(path, "SELECT (SELECT count(*) FROM chunks) - (SELECT sum(chunks) FROM documents)"), 0);
  EXPECT_EQ(scalar(path, "SELECT count(*) FROM chunk_facts WHERE chunk_id NOT IN (SELECT id FROM chunks)"), 0);
  // FTS5 external content: the index must match the content table exactly
  sqlite3* db = nullptr;
  sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr);
  char* err = nullptr;
  EXPECT_EQ(sqlite3_exec(db, "INSERT INTO chunk_fts(chunk_fts, rank) VALUES ('integrity-check', 1)", nullptr, nullptr, &err),
            SQLITE_OK)
      << (err ? err : "");
  sqlite3_free(err);
  sqlite3_close(db);
}

}  // namespace

TEST(KnowledgeStore, OpensEmptyInMemory) {
  auto s = knowledge_store::open(":memory:");
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->chunk_count(), 0);
  EXPECT_FALSE(s->embedding_model());
  auto docs = s->list_documents();
  ASSERT_TRUE(docs);
  EXPECT_TRUE(docs->empty());
  auto none = s->find_document("x.md");
  ASSERT_TRUE(none);
  EXPECT_FALSE(*none);
}

TEST(KnowledgeStore, FileStoreIsWalAtSchemaV3AndPersists) {
  temp_dir dir;
  const std::string path = dir.file("kb.sqlite");
  auto emb = make_builtin_embedder();
  long long id = 0;
  {
    auto s = knowledge_store::open(path);
    ASSERT_TRUE(s) << s.error().message;
    auto r = s->add_document(bytes_of(long_markdown("porcelain", 2, 3)), "porcelain.md", *emb, true);
    ASSERT_TRUE(r) << r.error().message;
    id = r->document.id;
  }
  EXPECT_EQ(text_scalar(path, "PRAGMA journal_mode"), "wal");
  EXPECT_EQ(scalar(path, "PRAGMA user_version"), 3);
  auto s = knowledge_store::open(path);
  ASSERT_TRUE(s) << s.error().message;
  auto docs = s->list_documents();
  ASSERT_TRUE(docs);
  ASSERT_EQ(docs->size(), 1u);
  EXPECT_EQ((*docs)[0].id, id);
  EXPECT_EQ((*docs)[0].name, "porcelain.md");
  EXPECT_EQ((*docs)[0].title, "porcelain notes");
  EXPECT_EQ((*docs)[0].format, "markdown");
  EXPECT_TRUE((*docs)[0].builtin);
  EXPECT_EQ((*docs)[0].content_hash.size(), 64u);
  EXPECT_EQ((*docs)[0].added_utc.size(), 20u);  // 2025-01-01T00:00:00Z
  ASSERT_TRUE(s->embedding_model());
  EXPECT_EQ(s->embedding_model()->first, "builtin-hash-ngram-v1");
  EXPECT_EQ(s->embedding_model()->second, 512);
  EXPECT_EQ(scalar(path, "SELECT DISTINCT dim FROM embeddings"), 512);
  EXPECT_EQ(scalar(path, "SELECT length(vector) FROM embeddings LIMIT 1"), 2048);
  expect_no_orphans(path);
}

TEST(KnowledgeStore, RecordsPdfPageProvenance) {
  llmaterial::rag::testing::pdf_writer w;
  w.add_text_page({"1 Glass", "", "Soda-lime glass is near 6.3."});
  w.add_drawing_page();
  w.add_text_page({"2 Ceramics", "", "Porcelain is near 6."});
  auto s = knowledge_store::open(":memory:");
  auto emb = make_builtin_embedder();
  auto r = s->add_document(bytes_of(w.finish("Handbook")), "handbook.pdf", *emb);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->result, ingest_report::outcome::added);
  EXPECT_EQ(r->document.pages, 3);
  EXPECT_EQ(r->document.format, "pdf");
  EXPECT_EQ(r->document.title, "Handbook");
  EXPECT_EQ(r->document.chunks, 2);
  ASSERT_EQ(r->warnings.size(), 1u);  // page 2 has no text
  auto hits = s->search_bm25("porcelain", 5);
  ASSERT_TRUE(hits);
  ASSERT_EQ(hits->size(), 1u);
  const stored_chunk& c = hits->front().chunk;
  EXPECT_EQ(c.document, "handbook.pdf");
  EXPECT_EQ(c.document_id, r->document.id);
  EXPECT_EQ(c.page_start, 3);
  EXPECT_EQ(c.page_end, 3);
  EXPECT_EQ(c.heading_path, "2 Ceramics");
  EXPECT_EQ(c.ordinal, 1);
  auto again = s->get_chunk(c.id);
  ASSERT_TRUE(again);
  EXPECT_EQ(again->text, c.text);
}

TEST(KnowledgeStore, CitesThePageOfTheMatchedSentenceWithAHighlightedPassage) {
  // One section over two pages: one chunk, pages 1–2. The sentence about zirconia is on page 2.
  llmaterial::rag::testing::pdf_writer w;
  w.add_text_page({"1 Ceramics", "", "Porcelain has a relative permittivity near 6 at 60 GHz."});
  w.add_text_page({"Zirconia dental crowns reflect strongly: permittivity about 28."});
  auto s = knowledge_store::open(":memory:");
  auto emb = make_builtin_embedder();
  auto r = s->add_document(bytes_of(w.finish("Ceramics")), "ceramics.pdf", *emb);
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_EQ(r->document.chunks, 1);
  auto hits = hybrid_search(*s, *emb, "reflecting zirconia crowns");
  ASSERT_TRUE(hits) << hits.error().message;
  ASSERT_EQ(hits->size(), 1u);
  const hit& h = hits->front();
  EXPECT_EQ(h.chunk.page_start, 1);
  EXPECT_EQ(h.chunk.page_end, 2);
  EXPECT_TRUE(h.chunk.paged);
  ASSERT_EQ(h.chunk.page_marks.size(), 1u);
  EXPECT_TRUE(h.passage.matched);
  EXPECT_EQ(h.passage.page, 2);
  EXPECT_EQ(h.passage.offset, h.chunk.text.find("Zirconia"));
  // FTS5's tokenizer marks the terms: case-folded and stemmed ("reflecting" finds "reflect").
  EXPECT_NE(h.passage.text.find("**Zirconia**"), std::string::npos) << h.passage.text;
  EXPECT_NE(h.passage.text.find("**crowns**"), std::string::npos) << h.passage.text;
  EXPECT_NE(h.passage.text.find("**reflect**"), std::string::npos) << h.passage.text;
  EXPECT_EQ(h.passage.text.find("**Porcelain**"), std::string::npos) << h.passage.text;

  // A query whose words the chunk lacks (a vector-only hit): its opening, its first page.
  std::vector<hit> other{h};
  ASSERT_TRUE(s->mark_passages("tungsten", other));
  EXPECT_FALSE(other[0].passage.matched);
  EXPECT_EQ(other[0].passage.page, 1);
  EXPECT_EQ(other[0].passage.text.rfind("1 Ceramics", 0), 0u) << other[0].passage.text;
  // Query text with FTS5 syntax in it is plain words.
  ASSERT_TRUE(s->mark_passages("zirconia\" AND ( * ^ -", other));
  EXPECT_TRUE(other[0].passage.matched);
  EXPECT_EQ(other[0].passage.page, 2);
}

TEST(KnowledgeStore, ReuploadOfTheSameBytesIsANoOp) {
  auto s = knowledge_store::open(":memory:");
  auto emb = make_builtin_embedder();
  const std::string doc = long_markdown("glass", 2, 2);
  auto first = s->add_document(bytes_of(doc), "glass.md", *emb);
  ASSERT_TRUE(first);
  const long long chunks = s->chunk_count();
  auto hits1 = s->search_bm25("glass", 50);
  auto second = s->add_document(bytes_of(doc), "glass.md", *emb);
  ASSERT_TRUE(second);
  EXPECT_EQ(second->result, ingest_report::outcome::unchanged);
  EXPECT_EQ(second->document.id, first->document.id);
  EXPECT_EQ(s->chunk_count(), chunks);
  auto hits2 = s->search_bm25("glass", 50);
  ASSERT_EQ(hits1->size(), hits2->size());
  for (std::size_t i = 0; i < hits1->size(); ++i) EXPECT_EQ((*hits1)[i].chunk.id, (*hits2)[i].chunk.id);
  // the same bytes under another name are a duplicate too
  auto third = s->add_document(bytes_of(doc), "copy of glass.md", *emb);
  ASSERT_TRUE(third);
  EXPECT_EQ(third->result, ingest_report::outcome::unchanged);
  EXPECT_EQ(third->document.name, "glass.md");
  ASSERT_EQ(third->warnings.size(), 1u);
  EXPECT_NE(third->warnings[0].find("same content"), std::string::npos);
  EXPECT_EQ(s->list_documents()->size(), 1u);
}

TEST(KnowledgeStore, ChangedFileReplacesItsChunksWithoutOrphans) {
  temp_dir dir;
  const std::string path = dir.file("kb.sqlite");
  auto emb = make_builtin_embedder();
  auto s = knowledge_store::open(path);
  ASSERT_TRUE(s);
  ASSERT_TRUE(s->add_document(bytes_of(long_markdown("marble", 1, 2)), "other.md", *emb));
  auto v1 = s->add_document(bytes_of(long_markdown("zirconia", 4, 6)), "ceramics.md", *emb);
  ASSERT_TRUE(v1);
  const long long other_chunks = s->chunk_count() - v1->document.chunks;
  auto v2 = s->add_document(bytes_of(long_markdown("alumina", 1, 2)), "ceramics.md", *emb);
  ASSERT_TRUE(v2) << v2.error().message;
  EXPECT_EQ(v2->result, ingest_report::outcome::replaced);
  EXPECT_EQ(v2->document.id, v1->document.id);
  EXPECT_NE(v2->document.content_hash, v1->document.content_hash);
  EXPECT_EQ(s->chunk_count(), other_chunks + v2->document.chunks);
  EXPECT_TRUE(s->search_bm25("zirconia", 10)->empty());
  EXPECT_FALSE(s->search_bm25("alumina", 10)->empty());
  EXPECT_EQ(scalar(path, "SELECT count(*) FROM chunk_fts WHERE chunk_fts MATCH 'zirconia'"), 0);
  expect_no_orphans(path);
  // the vector index forgot the old chunks as well
  auto qv = emb->embed(std::vector<std::string>{"zirconia sample"});
  auto vh = s->search_vector(qv->front(), 100);
  ASSERT_TRUE(vh);
  for (const hit& h : *vh) EXPECT_EQ(h.chunk.text.find("zirconia"), std::string::npos);
  EXPECT_EQ(vh->size(), std::size_t(s->chunk_count()));
}

TEST(KnowledgeStore, RemoveDocumentAndNotFound) {
  temp_dir dir;
  const std::string path = dir.file("kb.sqlite");
  auto s = knowledge_store::open(path);
  auto emb = make_builtin_embedder();
  auto a = s->add_document(bytes_of(long_markdown("quartz", 1, 3)), "a.md", *emb);
  auto b = s->add_document(bytes_of(long_markdown("basalt", 1, 3)), "b.md", *emb);
  ASSERT_TRUE(a && b);
  auto qv = emb->embed(std::vector<std::string>{"quartz"});
  ASSERT_EQ(s->search_vector(qv->front(), 50)->size(), std::size_t(s->chunk_count()));  // cache filled
  ASSERT_TRUE(s->remove_document(a->document.id));
  EXPECT_EQ(s->chunk_count(), b->document.chunks);
  EXPECT_TRUE(s->search_bm25("quartz", 5)->empty());
  EXPECT_EQ(s->search_vector(qv->front(), 50)->size(), std::size_t(b->document.chunks));  // cache invalidated
  expect_no_orphans(path);
  auto gone = s->remove_document(a->document.id);
  ASSERT_FALSE(gone);
  EXPECT_EQ(gone.error().kind, error_kind::not_found);
  auto chunk = s->get_chunk(123456);
  ASSERT_FALSE(chunk);
  EXPECT_EQ(chunk.error().kind, error_kind::not_found);
  EXPECT_NE(chunk.error().message.find("123456"), std::string::npos);
}

TEST(KnowledgeStore, ParseErrorsPassThroughAndStoreNothing) {
  auto s = knowledge_store::open(":memory:");
  auto emb = make_builtin_embedder();
  llmaterial::rag::testing::pdf_writer w;
  w.add_drawing_page();
  auto scan = s->add_document(bytes_of(w.finish()), "scan.pdf", *emb);
  ASSERT_FALSE(scan);
  EXPECT_EQ(scan.error().kind, error_kind::no_text);
  auto docx = s->add_document(bytes_of(std::string("PK\x03\x04zzzz", 8)), "a.docx", *emb);
  ASSERT_FALSE(docx);
  EXPECT_EQ(docx.error().kind, error_kind::unsupported_format);
  EXPECT_TRUE(s->list_documents()->empty());
  EXPECT_FALSE(s->embedding_model());  // nothing recorded by failed ingests
}

TEST(KnowledgeStore, FailingEmbedderMidDocumentLeavesNoTrace) {
  temp_dir dir;
  const std::string path = dir.file("kb.sqlite");
  auto s = knowledge_store::open(path);
  auto emb = make_builtin_embedder();
  auto a = s->add_document(bytes_of(long_markdown("granite", 2, 2)), "granite.md", *emb);
  ASSERT_TRUE(a);
  const long long before = s->chunk_count();

  chunk_options small;  // many small chunks: > 3 batches of 64
  small.target_chars = 100;
  small.max_chars = 200;
  small.overlap_chars = 0;
  faulty_embedder bad(3);
  auto b = s->add_document(bytes_of(long_markdown("obsidian", 10, 30)), "obsidian.md", bad, false, small);
  ASSERT_FALSE(b);
  EXPECT_EQ(bad.calls, 3);
  EXPECT_EQ(b.error().kind, error_kind::backend);
  EXPECT_NE(b.error().message.find("obsidian.md"), std::string::npos) << b.error().message;
  EXPECT_NE(b.error().message.find("simulated outage"), std::string::npos);
  EXPECT_EQ(s->chunk_count(), before);
  ASSERT_EQ(s->list_documents()->size(), 1u);
  EXPECT_EQ(scalar(path, "SELECT count(*) FROM chunk_fts WHERE chunk_fts MATCH 'obsidian'"), 0);
  // a failing replacement keeps the old version
  faulty_embedder bad2(1);
  auto a2 = s->add_document(bytes_of(long_markdown("granite changed", 2, 2)), "granite.md", bad2);
  ASSERT_FALSE(a2);
  auto kept = s->find_document("granite.md");
  ASSERT_TRUE(kept && *kept);
  EXPECT_EQ((*kept)->content_hash, a->document.content_hash);
  EXPECT_EQ(s->chunk_count(), before);
  expect_no_orphans(path);
}

TEST(KnowledgeStore, KillDuringIngestLeavesNoHalfDocument) {
  temp_dir dir;
  const std::string path = dir.file("kb.sqlite");
  {
    auto s = knowledge_store::open(path);
    auto emb = make_builtin_embedder();
    ASSERT_TRUE(s->add_document(bytes_of(long_markdown("granite", 2, 2)), "granite.md", *emb));
  }
  const long long before = scalar(path, "SELECT count(*) FROM chunks");
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {  // child: ingest and get killed on the 3rd embedding batch
    auto s = knowledge_store::open(path);
    faulty_embedder killer(3, faulty_embedder::mode::kill);
    chunk_options small;
    small.target_chars = 100;
    small.max_chars = 200;
    (void)s->add_document(bytes_of(long_markdown("obsidian", 10, 30)), "obsidian.md", killer, false, small);
    ::_exit(0);  // not reached
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
  auto s = knowledge_store::open(path);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->list_documents()->size(), 1u);
  EXPECT_EQ(s->chunk_count(), before);
  expect_no_orphans(path);
}

TEST(KnowledgeStore, KillDuringReindexKeepsTheOldEmbeddings) {
  temp_dir dir;
  const std::string path = dir.file("kb.sqlite");
  chunk_options small;
  small.target_chars = 100;
  small.max_chars = 200;
  small.overlap_chars = 0;
  {
    auto s = knowledge_store::open(path);
    auto emb = make_builtin_embedder();
    ASSERT_TRUE(s->add_document(bytes_of(long_markdown("obsidian", 10, 30)), "obsidian.md", *emb, false, small));
    ASSERT_GT(s->chunk_count(), 3 * 64);
  }
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {  // child: reindex with 256 dims and get killed inside the write transaction
    auto s = knowledge_store::open(path);
    faulty_embedder killer(3, faulty_embedder::mode::kill, 256);
    (void)s->reindex(killer);
    ::_exit(0);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
  auto s = knowledge_store::open(path);
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_TRUE(s->embedding_model());
  EXPECT_EQ(s->embedding_model()->second, 512);
  EXPECT_EQ(scalar(path, "SELECT count(*) FROM embeddings WHERE dim = 512"), s->chunk_count());
  expect_no_orphans(path);
  auto emb = make_builtin_embedder();
  auto hits = hybrid_search(*s, *emb, "obsidian permittivity");
  ASSERT_TRUE(hits) << hits.error().message;
  EXPECT_FALSE(hits->empty());
}

TEST(KnowledgeStore, EmbeddingMismatchIsRefusedAndReindexFixesIt) {
  auto s = knowledge_store::open(":memory:");
  auto e512 = make_builtin_embedder(512);
  auto e256 = make_builtin_embedder(256);
  faulty_embedder other(-1, faulty_embedder::mode::fail, 512, "ollama:nomic-embed-text");
  ASSERT_TRUE(s->add_document(bytes_of(long_markdown("porcelain", 2, 3)), "p.md", *e512));

  auto add = s->add_document(bytes_of(long_markdown("glass", 1, 2)), "g.md", *e256);
  ASSERT_FALSE(add);
  EXPECT_EQ(add.error().kind, error_kind::mismatch);
  EXPECT_NE(add.error().message.find("builtin-hash-ngram-v1 (dim 512)"), std::string::npos) << add.error().message;
  EXPECT_NE(add.error().message.find("builtin-hash-ngram-v1 (dim 256)"), std::string::npos);
  EXPECT_NE(add.error().message.find("reindex"), std::string::npos);

  auto named = s->add_document(bytes_of(long_markdown("glass", 1, 2)), "g.md", other);
  ASSERT_FALSE(named);
  EXPECT_EQ(named.error().kind, error_kind::mismatch);
  EXPECT_NE(named.error().message.find("ollama:nomic-embed-text (dim 512)"), std::string::npos) << named.error().message;

  auto q = hybrid_search(*s, *e256, "porcelain");
  ASSERT_FALSE(q);
  EXPECT_EQ(q.error().kind, error_kind::mismatch);
  EXPECT_NE(q.error().message.find("(dim 512)"), std::string::npos);
  EXPECT_NE(q.error().message.find("(dim 256)"), std::string::npos);
  std::vector<float> short_vec(256, 0.1f);
  auto v = s->search_vector(short_vec, 3);
  ASSERT_FALSE(v);
  EXPECT_EQ(v.error().kind, error_kind::mismatch);

  auto n = s->reindex(*e256);
  ASSERT_TRUE(n) << n.error().message;
  EXPECT_EQ(*n, s->chunk_count());
  EXPECT_EQ(s->embedding_model()->second, 256);
  auto ok = hybrid_search(*s, *e256, "porcelain");
  ASSERT_TRUE(ok) << ok.error().message;
  EXPECT_FALSE(ok->empty());
  EXPECT_TRUE(ok->front().cosine.has_value());
  EXPECT_TRUE(s->add_document(bytes_of(long_markdown("glass", 1, 2)), "g.md", *e256));
  auto old = hybrid_search(*s, *e512, "porcelain");
  ASSERT_FALSE(old);
  EXPECT_EQ(old.error().kind, error_kind::mismatch);
}

TEST(KnowledgeStore, FailedReindexKeepsTheOldModel) {
  auto s = knowledge_store::open(":memory:");
  auto e512 = make_builtin_embedder(512);
  ASSERT_TRUE(s->add_document(bytes_of(long_markdown("porcelain", 2, 3)), "p.md", *e512));
  faulty_embedder bad(1, faulty_embedder::mode::fail, 256);
  auto r = s->reindex(bad);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::backend);
  EXPECT_EQ(s->embedding_model()->second, 512);
  auto hits = hybrid_search(*s, *e512, "porcelain");
  ASSERT_TRUE(hits);
  EXPECT_FALSE(hits->empty());
  EXPECT_TRUE(hits->front().cosine.has_value());
}

TEST(KnowledgeStore, NewerSchemaIsRefused) {
  temp_dir dir;
  const std::string path = dir.file("kb.sqlite");
  ASSERT_TRUE(knowledge_store::open(path));
  text_scalar(path, "PRAGMA user_version = 99");
  auto s = knowledge_store::open(path);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().kind, error_kind::storage);
  EXPECT_NE(s.error().message.find("schema v99"), std::string::npos) << s.error().message;
  EXPECT_NE(s.error().message.find("upgrade"), std::string::npos);
}

TEST(KnowledgeStore, NotADatabaseIsRefusedWithAHint) {
  temp_dir dir;
  const std::string path = dir.file("kb.sqlite");
  std::ofstream(path) << std::string(4096, 'z');
  auto s = knowledge_store::open(path);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().kind, error_kind::storage);
  EXPECT_NE(s.error().message.find(path), std::string::npos);
  EXPECT_NE(s.error().message.find("not a knowledge base or is corrupt"), std::string::npos) << s.error().message;
  auto missing = knowledge_store::open(dir.file("no/such/dir/kb.sqlite"));
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().kind, error_kind::storage);
}

TEST(KnowledgeStore, MovedStoreStaysUsable) {
  auto s = knowledge_store::open(":memory:");
  auto emb = make_builtin_embedder();
  ASSERT_TRUE(s->add_document(bytes_of(long_markdown("porcelain", 1, 2)), "p.md", *emb));
  knowledge_store moved = std::move(*s);
  EXPECT_GT(moved.chunk_count(), 0);
  EXPECT_FALSE(moved.search_bm25("porcelain", 3)->empty());
}

namespace {
void exec_sql(const std::string& path, const char* sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr), SQLITE_OK);
  char* err = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql, nullptr, nullptr, &err), SQLITE_OK) << (err ? err : "");
  sqlite3_free(err);
  sqlite3_close(db);
}
const char* k_facts_doc = "# Facts\n\nPorcelain has a relative permittivity of about 6. Copper is a good conductor.\n";
}  // namespace

TEST(KnowledgeStore, FactIndexFollowsDocumentsAndUpgradesOldStores) {
  temp_dir dir;
  const std::string path = dir.file("kb.sqlite");
  auto emb = make_builtin_embedder();
  {
    auto s = knowledge_store::open(path);
    ASSERT_TRUE(s) << s.error().message;
    ASSERT_TRUE(s->add_document(bytes_of(k_facts_doc), "facts.md", *emb));
  }
  const long long rows = scalar(path, "SELECT count(*) FROM chunk_facts");
  EXPECT_GE(rows, 2);  // porcelain (bulk) and copper (conductor)
  EXPECT_EQ(scalar(path, "SELECT count(*) FROM chunk_facts WHERE kind = 'conductor'"), 1);
  EXPECT_EQ(text_scalar(path, "SELECT value FROM meta WHERE key = 'fact_index_version'"),
            std::to_string(detail::k_fact_index_version));

  // A store written before the fact index (schema v1, no table, no version): opening upgrades it
  // and fills the index from the stored chunks.
  exec_sql(path, "DROP TABLE chunk_facts; ALTER TABLE chunks DROP COLUMN page_marks; "
                 "DELETE FROM meta WHERE key = 'fact_index_version'; PRAGMA user_version = 1;");
  {
    auto s = knowledge_store::open(path);
    ASSERT_TRUE(s) << s.error().message;
    auto hits = s->search_facts(reflection_target{(std::sqrt(6.0) - 1) / (std::sqrt(6.0) + 1), 0.02, 0.02}, 3);
    ASSERT_TRUE(hits) << hits.error().message;
    ASSERT_EQ(hits->size(), 1u);
    EXPECT_EQ(hits->front().chunk.document, "facts.md");
  }
  EXPECT_EQ(scalar(path, "PRAGMA user_version"), 3);
  EXPECT_EQ(scalar(path, "SELECT count(*) FROM chunk_facts"), rows);
  EXPECT_EQ(scalar(path, "SELECT count(*) FROM chunks WHERE page_marks = ''"), scalar(path, "SELECT count(*) FROM chunks"));

  // An index written by another extractor version is rebuilt (here: emptied and marked old).
  exec_sql(path, "DELETE FROM chunk_facts; UPDATE meta SET value = '0' WHERE key = 'fact_index_version';");
  {
    auto s = knowledge_store::open(path);
    ASSERT_TRUE(s) << s.error().message;
    // Removing the document removes its facts (cascade), leaving nothing behind.
    EXPECT_EQ(scalar(path, "SELECT count(*) FROM chunk_facts"), rows);
    auto doc = s->find_document("facts.md");
    ASSERT_TRUE(doc && *doc);
    ASSERT_TRUE(s->remove_document((*doc)->id));
  }
  EXPECT_EQ(scalar(path, "SELECT count(*) FROM chunk_facts"), 0);
  expect_no_orphans(path);
}

TEST(KnowledgeStore, AnotherConnectionsWritesAreSeenBySearches) {
  // A daemon keeps its store open while `llmaterial kb add` writes from another process: the
  // reader's in-memory vector and fact caches must notice the commit.
  temp_dir dir;
  const std::string path = dir.file("kb.sqlite");
  auto emb = make_builtin_embedder();
  auto reader = knowledge_store::open(path);
  ASSERT_TRUE(reader) << reader.error().message;
  auto writer = knowledge_store::open(path);
  ASSERT_TRUE(writer) << writer.error().message;
  ASSERT_TRUE(writer->add_document(bytes_of(k_facts_doc), "facts.md", *emb));
  const reflection_target porcelain{(std::sqrt(6.0) - 1) / (std::sqrt(6.0) + 1), 0.02, 0.02};
  auto before = reader->search_facts(porcelain, 5);
  ASSERT_TRUE(before) << before.error().message;
  EXPECT_EQ(before->size(), 1u);
  const std::string q = "Zirconia has a relative permittivity of about 6.1, close to porcelain.";
  auto v = emb->embed(std::span<const std::string>(&q, 1));
  ASSERT_TRUE(v);
  ASSERT_TRUE(reader->search_vector(v->front(), 5));  // loads the vector cache
  ASSERT_TRUE(writer->add_document(bytes_of("# Zirconia\n\n" + q + "\n"), "zirconia.md", *emb));
  auto after = reader->search_facts(porcelain, 5);
  ASSERT_TRUE(after) << after.error().message;
  EXPECT_EQ(after->size(), 2u);
  auto vec = reader->search_vector(v->front(), 5);
  ASSERT_TRUE(vec);
  ASSERT_FALSE(vec->empty());
  EXPECT_EQ(vec->front().chunk.document, "zirconia.md");
}
