// history_store: round trips, paging, error kinds, persistence, refusing files that are not ours
// without changing a byte of them, UTF-8 hygiene, corrupt rows, two connections, kill -9 mid-write.
#include <gtest/gtest.h>

#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cctype>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <thread>

#include "llmaterial/daemon/history_store.hpp"

using namespace llmaterial::daemon;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

class temp_dir {
 public:
  temp_dir() {
    std::string tmpl = (fs::temp_directory_path() / "llmaterial-history-XXXXXX").string();
    path_ = ::mkdtemp(tmpl.data());
  }
  temp_dir(const temp_dir&) = delete;
  temp_dir& operator=(const temp_dir&) = delete;
  ~temp_dir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (fs::path(path_) / name).string(); }

 private:
  std::string path_;
};

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

// Raw SQL on a file, outside the store (to build foreign files and corrupt rows).
void raw_exec(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr), SQLITE_OK);
  char* err = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err), SQLITE_OK) << sql << ": " << (err ? err : "");
  sqlite3_free(err);
  EXPECT_EQ(sqlite3_close(db), SQLITE_OK);
}

std::string raw_text(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  std::string v = "<error>";
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr) == SQLITE_OK && sqlite3_step(s) == SQLITE_ROW)
    v = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
  else
    ADD_FAILURE() << sql << ": " << sqlite3_errmsg(db);
  sqlite3_finalize(s);
  sqlite3_close(db);
  return v;
}

bool side_files_exist(const std::string& path) {
  return fs::exists(path + "-wal") || fs::exists(path + "-shm") || fs::exists(path + "-journal");
}

identification_record sample_identification(const std::string& material = "glass", double confidence = 0.82) {
  identification_record r;
  r.created_utc = "2026-12-17T10:11:12Z";
  r.kind = "identify";
  r.input_hashes = {{"capture", std::string(64, 'a')}, {"config", std::string(64, 'b')}, {"background", nullptr},
                    {"geometry", std::string(64, 'c')}};
  r.backend = "ollama";
  r.material = material;
  r.category = "dielectric";
  r.confidence = confidence;
  r.result = {{"material", material}, {"evidence", json::array({1, 2.5, "three"})}, {"nested", {{"ok", true}}}};
  r.timings_ms = {{"decode", 1.2}, {"dsp", 33.25}, {"retrieval", 4.0}, {"reasoning", 812.5}, {"total", 851.0}};
  return r;
}

calibration_record sample_calibration(const std::string& name = "demo sphere", double k_m2 = 0.0123456789) {
  calibration_record c;
  c.created_utc = "2026-12-17T09:00:00Z";
  c.name = name;
  c.k_m2 = k_m2;
  c.fingerprint = "iwr6843-60g-3tx4rx-abc123";
  c.calibration = {{"k_m2", k_m2}, {"reference", {{"kind", "sphere"}, {"radius_m", 0.05}}}, {"bins", json::array({3, 4})}};
  return c;
}

// Opens or fails the test (gtest turns the exception into a failure and the temp_dir still goes).
history_store open_ok(const std::string& path) {
  auto s = history_store::open(path);
  if (!s) throw std::runtime_error("open failed: " + s.error().message);
  return std::move(*s);
}

// Kills and reaps a child process on every way out of a test, so a failing ASSERT leaves no writer behind.
struct child_guard {
  pid_t pid = -1;
  ~child_guard() {
    if (pid > 0) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, nullptr, 0);
    }
  }
};

void expect_same(const identification_record& a, const identification_record& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.created_utc, b.created_utc);
  EXPECT_EQ(a.kind, b.kind);
  EXPECT_EQ(a.input_hashes, b.input_hashes);
  EXPECT_EQ(a.backend, b.backend);
  EXPECT_EQ(a.material, b.material);
  EXPECT_EQ(a.category, b.category);
  EXPECT_EQ(a.confidence, b.confidence);
  EXPECT_EQ(a.result, b.result);
  EXPECT_EQ(a.timings_ms, b.timings_ms);
}

void expect_same(const calibration_record& a, const calibration_record& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.created_utc, b.created_utc);
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.k_m2, b.k_m2);
  EXPECT_EQ(a.fingerprint, b.fingerprint);
  EXPECT_EQ(a.calibration, b.calibration);
}

// "YYYY-MM-DDTHH:MM:SSZ"
bool is_utc_timestamp(const std::string& s) {
  const std::string shape = "dddd-dd-ddTdd:dd:ddZ";
  if (s.size() != shape.size()) return false;
  for (std::size_t i = 0; i < s.size(); ++i)
    if (shape[i] == 'd' ? !std::isdigit(static_cast<unsigned char>(s[i])) : s[i] != shape[i]) return false;
  return true;
}

bool starts_with(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }

}  // namespace

TEST(HistoryStore, RoundTripsEveryIdentificationField) {
  auto store = open_ok(":memory:");
  auto rec = sample_identification("verre trempé — 玻璃 🪟");  // valid UTF-8 is stored as given
  auto id = store.add_identification(rec);
  ASSERT_TRUE(id) << id.error().message;
  EXPECT_EQ(*id, 1);
  rec.id = 1;
  auto got = store.get_identification(1);
  ASSERT_TRUE(got) << got.error().message;
  expect_same(*got, rec);
  EXPECT_EQ(got->result.at("evidence").at(1).get<double>(), 2.5);
  EXPECT_EQ(got->timings_ms.at("decode").get<double>(), 1.2);  // doubles survive the text form exactly

  // An analysis: no confidence, empty backend/material/category, created_utc assigned.
  identification_record analysis;
  analysis.kind = "analyze";
  analysis.input_hashes = {{"capture", "ff"}};
  analysis.result = {{"peaks", json::array()}};
  analysis.timings_ms = {{"total", 10.5}};
  auto id2 = store.add_identification(analysis);
  ASSERT_TRUE(id2) << id2.error().message;
  EXPECT_EQ(*id2, 2);
  auto got2 = store.get_identification(2);
  ASSERT_TRUE(got2) << got2.error().message;
  EXPECT_FALSE(got2->confidence.has_value());
  EXPECT_EQ(got2->kind, "analyze");
  EXPECT_EQ(got2->backend, "");
  EXPECT_EQ(got2->material, "");
  EXPECT_EQ(got2->category, "");
  EXPECT_EQ(got2->result, analysis.result);
  EXPECT_TRUE(is_utc_timestamp(got2->created_utc)) << got2->created_utc;
}

TEST(HistoryStore, RoundTripsEveryCalibrationField) {
  auto store = open_ok(":memory:");
  auto a = sample_calibration("sphere.bin", 0.0123456789);
  auto b = sample_calibration("demo sphere", 2.5e-7);
  auto ia = store.add_calibration(a);
  auto ib = store.add_calibration(b);
  ASSERT_TRUE(ia && ib);
  EXPECT_EQ(*ia, 1);
  EXPECT_EQ(*ib, 2);
  a.id = 1;
  b.id = 2;
  auto got = store.get_calibration(2);
  ASSERT_TRUE(got) << got.error().message;
  expect_same(*got, b);
  auto all = store.list_calibrations();
  ASSERT_TRUE(all) << all.error().message;
  ASSERT_EQ(all->size(), 2u);
  expect_same((*all)[0], a);
  expect_same((*all)[1], b);
  auto active = store.active_calibration();
  ASSERT_TRUE(active);
  EXPECT_FALSE(active->has_value());
}

TEST(HistoryStore, ListsNewestFirstWithPaging) {
  auto store = open_ok(":memory:");
  for (int i = 1; i <= 5; ++i) ASSERT_TRUE(store.add_identification(sample_identification("m" + std::to_string(i))));
  auto ids = [&](int limit, long long offset) {
    auto p = store.list_identifications(limit, offset);
    EXPECT_TRUE(p) << p.error().message;
    std::vector<long long> out;
    if (!p) return out;
    EXPECT_EQ(p->total, 5);
    for (const auto& r : p->items) {
      EXPECT_EQ(r.material, "m" + std::to_string(r.id));
      out.push_back(r.id);
    }
    return out;
  };
  EXPECT_EQ(ids(2, 0), (std::vector<long long>{5, 4}));
  EXPECT_EQ(ids(2, 2), (std::vector<long long>{3, 2}));
  EXPECT_EQ(ids(2, 4), (std::vector<long long>{1}));
  EXPECT_EQ(ids(2, 5), (std::vector<long long>{}));
  EXPECT_EQ(ids(1000, 0), (std::vector<long long>{5, 4, 3, 2, 1}));
  EXPECT_EQ(ids(1, 3), (std::vector<long long>{2}));

  auto empty = open_ok(":memory:").list_identifications(10, 0);
  ASSERT_TRUE(empty);
  EXPECT_EQ(empty->total, 0);
  EXPECT_TRUE(empty->items.empty());
}

TEST(HistoryStore, RefusesInvalidPaging) {
  auto store = open_ok(":memory:");
  for (int limit : {0, -1, 1001}) {
    auto p = store.list_identifications(limit, 0);
    ASSERT_FALSE(p) << limit;
    EXPECT_EQ(p.error().what, store_error::kind::invalid_argument);
    EXPECT_EQ(p.error().message,
              "daemon store :memory:: list_identifications: limit must be 1..1000 (got " + std::to_string(limit) + ")");
  }
  auto p = store.list_identifications(10, -1);
  ASSERT_FALSE(p);
  EXPECT_EQ(p.error().what, store_error::kind::invalid_argument);
  EXPECT_NE(p.error().message.find("offset must be 0 or more (got -1)"), std::string::npos) << p.error().message;
}

TEST(HistoryStore, NotFoundNamesTheId) {
  auto store = open_ok(":memory:");
  auto g = store.get_identification(42);
  ASSERT_FALSE(g);
  EXPECT_EQ(g.error().what, store_error::kind::not_found);
  EXPECT_TRUE(starts_with(g.error().message, "daemon store :memory:: no identification with id 42;")) << g.error().message;
  auto c = store.get_calibration(7);
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error().what, store_error::kind::not_found);
  EXPECT_TRUE(starts_with(c.error().message, "daemon store :memory:: no calibration with id 7;")) << c.error().message;
  auto s = store.set_active_calibration(7);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().what, store_error::kind::not_found);
  auto r = store.remove_calibration(7);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().what, store_error::kind::not_found);
  EXPECT_NE(r.error().message.find("id 7"), std::string::npos);
  auto active = store.active_calibration();
  ASSERT_TRUE(active);
  EXPECT_FALSE(active->has_value());
}

TEST(HistoryStore, RefusesInvalidRecordsAndStoresNothing) {
  auto store = open_ok(":memory:");
  auto bad_kind = sample_identification();
  bad_kind.kind = "guess";
  auto nan_conf = sample_identification("glass", std::nan(""));
  for (const auto& r : {bad_kind, nan_conf}) {
    auto id = store.add_identification(r);
    ASSERT_FALSE(id);
    EXPECT_EQ(id.error().what, store_error::kind::invalid_argument) << id.error().message;
  }
  auto id = store.add_calibration(sample_calibration("x", INFINITY));
  ASSERT_FALSE(id);
  EXPECT_EQ(id.error().what, store_error::kind::invalid_argument);
  EXPECT_EQ(id.error().message, "daemon store :memory:: calibration k_m2 must be finite");
  EXPECT_EQ(store.list_identifications(10, 0)->total, 0);
  EXPECT_TRUE(store.list_calibrations()->empty());
  auto empty = history_store::open("");
  ASSERT_FALSE(empty);
  EXPECT_EQ(empty.error().what, store_error::kind::invalid_argument);
}

TEST(HistoryStore, PersistsAcrossReopen) {
  temp_dir dir;
  const std::string path = dir.file("daemon.sqlite");
  auto rec = sample_identification();
  auto cal1 = sample_calibration("first", 1.5);
  auto cal2 = sample_calibration("second", 2.5);
  {
    auto store = open_ok(path);
    ASSERT_EQ(*store.add_identification(rec), 1);
    ASSERT_EQ(*store.add_identification(sample_identification("metal", 0.99)), 2);
    ASSERT_EQ(*store.add_calibration(cal1), 1);
    ASSERT_EQ(*store.add_calibration(cal2), 2);
    ASSERT_TRUE(store.set_active_calibration(2));
    ASSERT_TRUE(store.set_active_calibration(1));  // replaces, does not add
  }
  EXPECT_EQ(raw_text(path, "PRAGMA journal_mode"), "wal");
  EXPECT_EQ(raw_text(path, "PRAGMA user_version"), "1");
  EXPECT_EQ(raw_text(path, "PRAGMA application_id"), std::to_string(0x4C4D4853));
  EXPECT_EQ(raw_text(path, "SELECT count(*) FROM active_calibration"), "1");

  auto store = open_ok(path);
  auto page = store.list_identifications(10, 0);
  ASSERT_TRUE(page) << page.error().message;
  ASSERT_EQ(page->total, 2);
  ASSERT_EQ(page->items.size(), 2u);
  rec.id = 1;
  expect_same(page->items[1], rec);
  EXPECT_EQ(page->items[0].material, "metal");
  auto cals = store.list_calibrations();
  ASSERT_TRUE(cals);
  ASSERT_EQ(cals->size(), 2u);
  cal1.id = 1;
  cal2.id = 2;
  expect_same((*cals)[0], cal1);
  expect_same((*cals)[1], cal2);
  auto active = store.active_calibration();
  ASSERT_TRUE(active);
  EXPECT_EQ(*active, std::optional<long long>(1));
  // The next id continues after reopening.
  EXPECT_EQ(*store.add_identification(rec), 3);
}

TEST(HistoryStore, RemovingTheActiveCalibrationClearsIt) {
  temp_dir dir;
  const std::string path = dir.file("daemon.sqlite");
  {
    auto store = open_ok(path);
    ASSERT_EQ(*store.add_calibration(sample_calibration("a")), 1);
    ASSERT_EQ(*store.add_calibration(sample_calibration("b")), 2);
    ASSERT_EQ(*store.add_calibration(sample_calibration("c")), 3);
    ASSERT_TRUE(store.set_active_calibration(2));
    ASSERT_TRUE(store.remove_calibration(1));  // not the active one: active stays
    EXPECT_EQ(*store.active_calibration(), std::optional<long long>(2));
    ASSERT_TRUE(store.remove_calibration(2));
    EXPECT_EQ(*store.active_calibration(), std::nullopt);
    ASSERT_TRUE(store.remove_calibration(3));
    // Ids are never reused: a client still holding 3 must not get another calibration.
    EXPECT_EQ(*store.add_calibration(sample_calibration("d")), 4);
    ASSERT_TRUE(store.set_active_calibration(4));
    ASSERT_TRUE(store.clear_active_calibration());
    EXPECT_EQ(*store.active_calibration(), std::nullopt);
    ASSERT_TRUE(store.clear_active_calibration());  // no-op
    ASSERT_TRUE(store.set_active_calibration(4));
  }
  auto store = open_ok(path);
  EXPECT_EQ(*store.active_calibration(), std::optional<long long>(4));
  auto cals = store.list_calibrations();
  ASSERT_TRUE(cals);
  ASSERT_EQ(cals->size(), 1u);
  EXPECT_EQ((*cals)[0].name, "d");
  EXPECT_EQ(store.get_calibration(2).error().what, store_error::kind::not_found);
}

TEST(HistoryStore, RefusesNonSqliteFileWithoutTouchingIt) {
  temp_dir dir;
  for (const std::string& bytes : {std::string("this is a capture, not a database\n"),
                                   std::string("SQLite format 3") + std::string(200, 'x'),  // no NUL after the magic
                                   std::string("SQLite format 3\0", 16)}) {                  // shorter than a header
    const std::string path = dir.file("daemon.sqlite");
    write_bytes(path, bytes);
    auto s = history_store::open(path);
    ASSERT_FALSE(s);
    EXPECT_EQ(s.error().what, store_error::kind::storage);
    EXPECT_TRUE(starts_with(s.error().message, "daemon store " + path + ": the file is not an SQLite database"))
        << s.error().message;
    EXPECT_NE(s.error().message.find("left unchanged"), std::string::npos);
    EXPECT_EQ(read_bytes(path), bytes);
    EXPECT_FALSE(side_files_exist(path));
  }
}

TEST(HistoryStore, RefusesForeignDatabaseWithoutTouchingIt) {
  temp_dir dir;
  const std::string path = dir.file("daemon.sqlite");
  raw_exec(path, "CREATE TABLE foo(x INTEGER); INSERT INTO foo VALUES (1), (2);");
  const std::string before = read_bytes(path);
  ASSERT_GT(before.size(), 100u);
  ASSERT_FALSE(side_files_exist(path));
  auto s = history_store::open(path);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().what, store_error::kind::storage);
  EXPECT_TRUE(starts_with(s.error().message, "daemon store " + path +
                                                 ": the file is another application's SQLite database (application_id "
                                                 "0x00000000, tables foo), not a daemon store"))
      << s.error().message;
  EXPECT_EQ(read_bytes(path), before);
  EXPECT_FALSE(side_files_exist(path));
  EXPECT_EQ(raw_text(path, "PRAGMA journal_mode"), "delete");
}

TEST(HistoryStore, RefusesForeignWalDatabaseWithoutCreatingSideFiles) {
  // A read-only connection to a WAL file would create -wal and -shm beside it.
  temp_dir dir;
  const std::string path = dir.file("daemon.sqlite");
  raw_exec(path, "PRAGMA journal_mode = WAL; CREATE TABLE foo(x); CREATE TABLE bar(y);");
  ASSERT_FALSE(side_files_exist(path));  // a clean close removes them
  const std::string before = read_bytes(path);
  auto s = history_store::open(path);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().what, store_error::kind::storage);
  EXPECT_NE(s.error().message.find("tables bar, foo"), std::string::npos) << s.error().message;
  EXPECT_EQ(read_bytes(path), before);
  EXPECT_FALSE(side_files_exist(path));
}

TEST(HistoryStore, RefusesOtherApplicationIdFromTheHeader) {
  temp_dir dir;
  const std::string path = dir.file("daemon.sqlite");
  raw_exec(path, "PRAGMA application_id = 305419896; PRAGMA user_version = 1;");  // 0x12345678, no tables
  const std::string before = read_bytes(path);
  auto s = history_store::open(path);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("application_id 0x12345678"), std::string::npos) << s.error().message;
  EXPECT_EQ(read_bytes(path), before);
  EXPECT_FALSE(side_files_exist(path));
}

TEST(HistoryStore, RefusesNewerSchemaWithoutTouchingIt) {
  temp_dir dir;
  const std::string path = dir.file("daemon.sqlite");
  {
    auto store = open_ok(path);
    ASSERT_TRUE(store.add_identification(sample_identification()));
  }
  raw_exec(path, "PRAGMA user_version = 99;");
  ASSERT_FALSE(side_files_exist(path));
  const std::string before = read_bytes(path);
  auto s = history_store::open(path);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().what, store_error::kind::storage);
  EXPECT_EQ(s.error().message, "daemon store " + path +
                                   ": schema v99 is newer than this build knows (v1); upgrade LLMaterial or use another "
                                   "data directory; the file was left unchanged");
  EXPECT_EQ(read_bytes(path), before);
  EXPECT_FALSE(side_files_exist(path));
  EXPECT_EQ(raw_text(path, "PRAGMA user_version"), "99");
}

TEST(HistoryStore, OpensAnEmptyFileAsANewStore) {
  temp_dir dir;
  const std::string path = dir.file("daemon.sqlite");
  write_bytes(path, "");
  auto store = open_ok(path);
  EXPECT_EQ(*store.add_identification(sample_identification()), 1);
  auto missing_dir = history_store::open(dir.file("no/such/dir/daemon.sqlite"));
  ASSERT_FALSE(missing_dir);
  EXPECT_EQ(missing_dir.error().what, store_error::kind::storage);
  EXPECT_TRUE(starts_with(missing_dir.error().message, "daemon store " + dir.file("no/such/dir/daemon.sqlite") + ": opening failed"))
      << missing_dir.error().message;
}

TEST(HistoryStore, InvalidUtf8RoundTripsAsReplacement) {
  auto store = open_ok(":memory:");
  auto rec = sample_identification("Gla\xffss");
  rec.category = "di\xc3";             // truncated two-byte sequence at the end
  rec.backend = "\xed\xa0\x80x";       // an encoded surrogate: three invalid bytes
  rec.result = {{"material", "Gla\xffss"}, {"note", "a\xfe b"}};
  ASSERT_EQ(*store.add_identification(rec), 1);
  auto cal = sample_calibration("sph\xe9re.bin");  // Latin-1 file name
  ASSERT_EQ(*store.add_calibration(cal), 1);

  auto page = store.list_identifications(10, 0);
  ASSERT_TRUE(page) << page.error().message;
  ASSERT_EQ(page->items.size(), 1u);
  const auto& got = page->items[0];
  EXPECT_EQ(got.material, "Gla\xEF\xBF\xBDss");
  EXPECT_EQ(got.category, "di\xEF\xBF\xBD");
  EXPECT_EQ(got.backend, "\xEF\xBF\xBD\xEF\xBF\xBD\xEF\xBF\xBDx");
  EXPECT_EQ(got.result.at("material").get<std::string>(), "Gla\xEF\xBF\xBDss");
  EXPECT_EQ(got.result.at("note").get<std::string>(), "a\xEF\xBF\xBD b");
  EXPECT_EQ(got.result.dump(), R"({"material":"Gla)" "\xEF\xBF\xBD" R"(ss","note":"a)" "\xEF\xBF\xBD" R"( b"})");
  auto cals = store.list_calibrations();
  ASSERT_TRUE(cals) << cals.error().message;
  EXPECT_EQ((*cals)[0].name, "sph\xEF\xBF\xBDre.bin");
}

TEST(HistoryStore, CorruptRowIsAStorageErrorNamingIt) {
  temp_dir dir;
  const std::string path = dir.file("daemon.sqlite");
  auto store = open_ok(path);
  ASSERT_EQ(*store.add_identification(sample_identification()), 1);
  ASSERT_EQ(*store.add_identification(sample_identification()), 2);
  ASSERT_EQ(*store.add_calibration(sample_calibration()), 1);
  // Another writer (a hand edit) leaves a truncated JSON, raw invalid UTF-8 and a non-JSON calibration.
  raw_exec(path,
           "UPDATE identifications SET result = '{\"material\": ' WHERE id = 2;"
           "UPDATE identifications SET material = CAST(X'47FF' AS TEXT) WHERE id = 1;"
           "UPDATE calibrations SET calibration = 'not json' WHERE id = 1;");
  auto bad = store.get_identification(2);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().what, store_error::kind::storage);
  EXPECT_EQ(bad.error().message, "daemon store " + path +
                                     ": identification 2 is corrupt: its result is not valid JSON; delete the row or "
                                     "restore a backup");
  auto list = store.list_identifications(10, 0);
  ASSERT_FALSE(list);
  EXPECT_NE(list.error().message.find("identification 2 is corrupt"), std::string::npos);
  auto good = store.get_identification(1);
  ASSERT_TRUE(good) << good.error().message;
  EXPECT_EQ(good->material, "G\xEF\xBF\xBD");  // raw bytes from outside come back as valid UTF-8
  auto page = store.list_identifications(1, 1);  // paging past the bad row works
  ASSERT_TRUE(page);
  EXPECT_EQ(page->items.at(0).id, 1);
  auto cal = store.list_calibrations();
  ASSERT_FALSE(cal);
  EXPECT_NE(cal.error().message.find("calibration 1 is corrupt: its calibration is not valid JSON"), std::string::npos)
      << cal.error().message;
}

TEST(HistoryStore, TwoStoresOnOneFileSeeEachOthersWrites) {
  temp_dir dir;
  const std::string path = dir.file("daemon.sqlite");
  auto a = open_ok(path);
  auto b = open_ok(path);
  EXPECT_EQ(b.list_identifications(10, 0)->total, 0);
  ASSERT_EQ(*a.add_identification(sample_identification("wood")), 1);
  auto seen = b.list_identifications(10, 0);
  ASSERT_TRUE(seen) << seen.error().message;
  ASSERT_EQ(seen->total, 1);
  EXPECT_EQ(seen->items.at(0).material, "wood");
  ASSERT_EQ(*b.add_calibration(sample_calibration()), 1);
  ASSERT_TRUE(b.set_active_calibration(1));
  EXPECT_EQ(*a.active_calibration(), std::optional<long long>(1));
  ASSERT_EQ(*a.add_identification(sample_identification("metal")), 2);  // ids stay unique across writers
  EXPECT_EQ(b.get_identification(2)->material, "metal");
  ASSERT_TRUE(a.remove_calibration(1));
  EXPECT_EQ(*b.active_calibration(), std::nullopt);
}

TEST(HistoryStore, KillDuringWritesLeavesTheLastCommittedState) {
  temp_dir dir;
  const std::string path = dir.file("daemon.sqlite");
  { open_ok(path); }
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  child_guard guard{child};
  if (child == 0) {
    // Writes until killed: big rows (several WAL pages each), a calibration and an activation per round.
    auto s = history_store::open(path);
    if (!s) ::_exit(2);
    for (long long n = 1;; ++n) {
      auto r = sample_identification("m" + std::to_string(n));
      r.result = {{"seq", n}, {"payload", std::string(20000, char('a' + n % 26))}};
      if (!s->add_identification(r)) ::_exit(3);
      auto c = s->add_calibration(sample_calibration("c" + std::to_string(n)));
      if (!c || !s->set_active_calibration(*c)) ::_exit(4);
    }
  }
  // Kill once the child is well into its writes.
  auto watcher = open_ok(path);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (std::chrono::steady_clock::now() < deadline) {
    auto p = watcher.list_identifications(1, 0);
    if (p && p->total >= 30) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ::kill(child, SIGKILL);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  guard.pid = -1;
  ASSERT_TRUE(WIFSIGNALED(status)) << "child exited early with " << WEXITSTATUS(status);

  auto store = open_ok(path);
  auto first = store.list_identifications(1, 0);
  ASSERT_TRUE(first) << first.error().message;
  const long long total = first->total;
  ASSERT_GE(total, 30);
  long long expect_id = total;  // no gap, no half row: ids total..1, each row whole
  for (long long offset = 0; offset < total; offset += 1000) {
    auto page = store.list_identifications(1000, offset);
    ASSERT_TRUE(page) << page.error().message;
    for (const auto& r : page->items) {
      ASSERT_EQ(r.id, expect_id);
      EXPECT_EQ(r.result.at("seq").get<long long>(), r.id);
      EXPECT_EQ(r.result.at("payload").get<std::string>(), std::string(20000, char('a' + r.id % 26)));
      --expect_id;
    }
  }
  EXPECT_EQ(expect_id, 0);
  auto cals = store.list_calibrations();
  ASSERT_TRUE(cals) << cals.error().message;
  const auto ncal = static_cast<long long>(cals->size());
  EXPECT_TRUE(ncal == total || ncal == total - 1) << ncal << " calibrations for " << total << " identifications";
  auto active = store.active_calibration();
  ASSERT_TRUE(active && active->has_value());
  EXPECT_TRUE(**active == ncal || **active == ncal - 1) << **active;  // killed between add and activate at worst
  EXPECT_TRUE(store.add_identification(sample_identification()));
}
