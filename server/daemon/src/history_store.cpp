// The daemon's SQLite store (history_store.hpp).
//
// Schema (v1; `PRAGMA user_version` holds the version, each migration runs in one transaction that
// also records the version; `PRAGMA application_id` = k_application_id marks the file as ours):
//   identifications(id AUTOINCREMENT, created_utc, kind, input_hashes JSON, backend, material,
//                   category, confidence REAL NULL, result JSON, timings_ms JSON)
//   calibrations(id AUTOINCREMENT, created_utc, name, k_m2, fingerprint (indexed), calibration JSON)
//   active_calibration(only = 1, calibration_id → calibrations ON DELETE CASCADE)
// AUTOINCREMENT so a removed calibration's id is never handed out again: a client still holding it
// gets not_found instead of another calibration.
//
// Opening in three steps, so that a file which is not ours is never written to:
//  1. the 100-byte header is read as plain bytes: not "SQLite format 3" → refused; an application_id
//     that is neither 0 nor ours → refused;
//  2. the file is inspected on a read-only connection (application_id, user_version, whether it
//     holds any schema). A read-only connection to a WAL-mode file still creates -wal and -shm
//     files beside it, so when the header says WAL and no -wal file exists (the file alone is the
//     whole database) it is opened `immutable=1`, which creates nothing;
//  3. only then the read-write connection: inspected again (the file may have been replaced), WAL,
//     pragmas, and migrations under BEGIN IMMEDIATE, re-reading the version inside the transaction
//     so two processes opening a fresh file at once do not both migrate.
#include "llmaterial/daemon/history_store.hpp"

#include <sqlite3.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <string_view>
#include <unordered_map>
#include <utility>

namespace llmaterial::daemon {

namespace {

constexpr int k_schema_version = 1;
constexpr std::uint32_t k_application_id = 0x4C4D4853;  // "LMHS": LLMaterial history store

struct migration {
  int version;
  const char* sql;
};

constexpr migration k_migrations[] = {
    {1, R"sql(
CREATE TABLE identifications(
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  created_utc TEXT NOT NULL,
  kind TEXT NOT NULL,
  input_hashes TEXT NOT NULL,
  backend TEXT NOT NULL,
  material TEXT NOT NULL,
  category TEXT NOT NULL,
  confidence REAL,
  result TEXT NOT NULL,
  timings_ms TEXT NOT NULL);
CREATE TABLE calibrations(
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  created_utc TEXT NOT NULL,
  name TEXT NOT NULL,
  k_m2 REAL NOT NULL,
  fingerprint TEXT NOT NULL,
  calibration TEXT NOT NULL);
CREATE INDEX calibrations_by_fingerprint ON calibrations(fingerprint);
CREATE TABLE active_calibration(
  only INTEGER PRIMARY KEY CHECK (only = 1),
  calibration_id INTEGER NOT NULL REFERENCES calibrations(id) ON DELETE CASCADE);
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

// Each byte that does not start a well-formed sequence (RFC 3629: no overlongs, no surrogates,
// nothing above U+10FFFF) becomes U+FFFD. Valid input comes back unchanged.
std::string valid_utf8(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  std::size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x80) {
      out.push_back(char(c));
      ++i;
      continue;
    }
    std::size_t n = 0;  // continuation bytes
    char32_t cp = 0, min = 0;
    if ((c & 0xE0) == 0xC0) n = 1, cp = c & 0x1F, min = 0x80;
    else if ((c & 0xF0) == 0xE0) n = 2, cp = c & 0x0F, min = 0x800;
    else if ((c & 0xF8) == 0xF0) n = 3, cp = c & 0x07, min = 0x10000;
    bool ok = n > 0 && i + n < s.size();
    for (std::size_t k = 1; ok && k <= n; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + k]);
      ok = (cc & 0xC0) == 0x80;
      cp = (cp << 6) | (cc & 0x3F);
    }
    ok = ok && cp >= min && cp <= 0x10FFFF && !(cp >= 0xD800 && cp <= 0xDFFF);
    if (ok) {
      out.append(s.substr(i, n + 1));
      i += n + 1;
    } else {
      out.append("\xEF\xBF\xBD");
      ++i;
    }
  }
  return out;
}

const char* hint_for(int code) {
  switch (code & 0xFF) {
    case SQLITE_FULL: return "free disk space and retry";
    case SQLITE_BUSY:
    case SQLITE_LOCKED: return "another process holds the daemon store; stop it or retry";
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB: return "the file is not a daemon store or is corrupt; move it away (a new one is created) or restore a backup";
    case SQLITE_READONLY: return "the daemon store is read-only; check file permissions";
    case SQLITE_CANTOPEN: return "check that the data directory exists and is writable";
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

// A borrowed cached statement, reset and unbound when the borrow ends (so no read stays pending
// into the next transaction). Text and blobs are bound SQLITE_STATIC: the caller keeps them alive
// until the statement has been stepped.
class stmt {
 public:
  explicit stmt(sqlite3_stmt* s) noexcept : s_(s) {}
  stmt(stmt&& o) noexcept : s_(std::exchange(o.s_, nullptr)) {}
  stmt(const stmt&) = delete;
  stmt& operator=(const stmt&) = delete;
  stmt& operator=(stmt&&) = delete;
  ~stmt() { reset(); }
  void reset() noexcept {
    if (!s_) return;
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  stmt& bind(int i, long long v) { sqlite3_bind_int64(s_, i, v); return *this; }
  stmt& bind(int i, double v) { sqlite3_bind_double(s_, i, v); return *this; }
  stmt& bind(int i, std::string_view v) {
    sqlite3_bind_text(s_, i, v.data(), int(v.size()), SQLITE_STATIC);
    return *this;
  }
  stmt& bind(int i, const std::optional<double>& v) {
    if (v) sqlite3_bind_double(s_, i, *v);
    else sqlite3_bind_null(s_, i);
    return *this;
  }
  int step() noexcept { return sqlite3_step(s_); }
  long long i64(int c) const noexcept { return sqlite3_column_int64(s_, c); }
  double f64(int c) const noexcept { return sqlite3_column_double(s_, c); }
  bool is_null(int c) const noexcept { return sqlite3_column_type(s_, c) == SQLITE_NULL; }
  std::string raw_text(int c) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s_, c));
    return p ? std::string(p, std::size_t(sqlite3_column_bytes(s_, c))) : std::string();
  }
  // Hand-edited or pre-sanitising rows may hold invalid UTF-8; what leaves the store never does.
  std::string text(int c) const { return valid_utf8(raw_text(c)); }

 private:
  sqlite3_stmt* s_;
};

tl::unexpected<store_error> fail(store_error::kind k, std::string message) {
  return tl::unexpected(store_error{k, std::move(message)});
}

// ---- what is in the file --------------------------------------------------------------------------

// The first 100 bytes of an SQLite file, read without SQLite (https://sqlite.org/fileformat.html).
struct raw_header {
  bool exists = false;
  std::size_t bytes = 0;  // of the header that could be read (0 = empty file)
  bool sqlite = false;    // "SQLite format 3\0"
  bool wal = false;       // read/write versions (offsets 18, 19) = 2
  std::uint32_t application_id = 0;  // offset 68, big-endian
};

std::uint32_t big_endian_u32(const unsigned char* p) {
  return std::uint32_t(p[0]) << 24 | std::uint32_t(p[1]) << 16 | std::uint32_t(p[2]) << 8 | std::uint32_t(p[3]);
}

store_result<raw_header> read_raw_header(const std::string& path) {
  raw_header h;
  std::error_code ec;
  h.exists = std::filesystem::exists(path, ec);
  if (ec) return fail(store_error::kind::storage, "daemon store " + path + ": cannot inspect the file: " + ec.message());
  if (!h.exists) return h;
  std::ifstream in(path, std::ios::binary);
  if (!in) return fail(store_error::kind::storage, "daemon store " + path + ": cannot read the file; check its permissions");
  std::array<unsigned char, 100> b{};
  in.read(reinterpret_cast<char*>(b.data()), std::streamsize(b.size()));
  h.bytes = std::size_t(in.gcount());
  static constexpr char magic[] = "SQLite format 3";  // with its NUL: 16 bytes
  h.sqlite = h.bytes == b.size() && std::equal(magic, magic + sizeof magic, b.begin());
  if (h.sqlite) {
    h.wal = b[18] == 2 && b[19] == 2;
    h.application_id = big_endian_u32(b.data() + 68);
  }
  return h;
}

// A "file:" URI naming `path` with `query` (SQLite decodes %XX in the path part).
std::string file_uri(std::string path, const char* query) {
  while (path.size() > 1 && path[0] == '/' && path[1] == '/') path.erase(0, 1);  // "file://" would be an authority
  std::string uri = "file:";
  for (const char ch : path) {
    const auto c = static_cast<unsigned char>(ch);
    if (std::isalnum(c) || c == '/' || c == '-' || c == '.' || c == '_' || c == '~') {
      uri.push_back(ch);
    } else {
      char buf[4];
      std::snprintf(buf, sizeof buf, "%%%02X", unsigned(c));
      uri += buf;
    }
  }
  return uri + "?" + query;
}

std::string hex32(std::uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%08X", unsigned(v));
  return buf;
}

}  // namespace

// ---- impl ------------------------------------------------------------------------------------------

struct history_store::impl {
  std::string path;
  db_ptr db;  // declared before `statements`: members die in reverse order, statements first
  std::unordered_map<const char*, stmt_ptr> statements;  // keyed by the SQL's address (literals)

  std::string prefix() const { return "daemon store " + path + ": "; }

  // (Re)connects to `name` with the settings every connection gets (extended codes, busy timeout).
  store_result<void> connect(const std::string& name, int flags, std::string_view what) {
    statements.clear();  // finalised before their connection closes
    sqlite3* raw = nullptr;
    const int rc = sqlite3_open_v2(name.c_str(), &raw, flags | SQLITE_OPEN_NOMUTEX, nullptr);
    db.reset(raw);  // sqlite3_open_v2 hands out a handle even on failure, for its message
    if (rc != SQLITE_OK) return fail_sql(what, rc);
    sqlite3_extended_result_codes(raw, 1);
    sqlite3_busy_timeout(raw, 5000);
    return {};
  }

  store_error sql_error(std::string_view what, int code) const {
    const char* msg = db ? sqlite3_errmsg(db.get()) : sqlite3_errstr(code);
    return store_error{store_error::kind::storage, prefix() + std::string(what) + " failed: " + msg + " (" +
                                                       sqlite3_errstr(code) + "); " + hint_for(code)};
  }
  tl::unexpected<store_error> fail_sql(std::string_view what, int code) const { return tl::unexpected(sql_error(what, code)); }
  tl::unexpected<store_error> fail_here(store_error::kind k, std::string_view message) const {
    return fail(k, prefix() + std::string(message));
  }

  store_result<void> exec(const char* sql, std::string_view what) {
    const int rc = sqlite3_exec(db.get(), sql, nullptr, nullptr, nullptr);
    if (rc != SQLITE_OK) return fail_sql(what, rc);
    return {};
  }

  store_result<stmt> prepare(const char* sql) {
    auto it = statements.find(sql);
    if (it == statements.end()) {
      sqlite3_stmt* s = nullptr;
      const int rc = sqlite3_prepare_v3(db.get(), sql, -1, SQLITE_PREPARE_PERSISTENT, &s, nullptr);
      if (rc != SQLITE_OK) return fail_sql("preparing a statement", rc);
      it = statements.emplace(sql, stmt_ptr(s)).first;
    }
    return store_result<stmt>(tl::in_place, it->second.get());
  }

  // One integer from a query without parameters (pragmas, counts).
  store_result<long long> scalar(const char* sql, std::string_view what) {
    auto s = prepare(sql);
    if (!s) return tl::unexpected(s.error());
    const int rc = s->step();
    if (rc != SQLITE_ROW) return fail_sql(what, rc);
    return s->i64(0);
  }

  // The schema version when the connection's file is this store (0: an empty database, ready to be
  // migrated); otherwise why it is not. Reads only. `refusal` ends the refusing messages.
  store_result<int> inspect(std::string_view refusal) {
    auto app = scalar("PRAGMA application_id", "reading the file");
    if (!app) {
      app.error().message += std::string(refusal);
      return tl::unexpected(app.error());
    }
    auto version = scalar("PRAGMA user_version", "reading the schema version");
    if (!version) return tl::unexpected(version.error());
    auto objects = scalar("SELECT count(*) FROM sqlite_master", "reading the schema");
    if (!objects) return tl::unexpected(objects.error());
    const auto app_id = std::uint32_t(*app);
    if (app_id == k_application_id && *version > k_schema_version)
      return fail_here(store_error::kind::storage,
                       "schema v" + std::to_string(*version) + " is newer than this build knows (v" +
                           std::to_string(k_schema_version) + "); upgrade LLMaterial or use another data directory" +
                           std::string(refusal));
    if (app_id == k_application_id && *version >= 1) return int(*version);
    if ((app_id == 0 || app_id == k_application_id) && *version == 0 && *objects == 0) return 0;
    return fail_here(store_error::kind::storage, "the file is another application's SQLite database (" + foreign_summary(app_id) +
                                                     "), not a daemon store; move it away or use another data directory" +
                                                     std::string(refusal));
  }

  // "application_id 0x..., tables foo, bar" — what a user needs to recognise whose file it is.
  std::string foreign_summary(std::uint32_t app_id) {
    std::string out = "application_id " + hex32(app_id);
    auto s = prepare("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name LIMIT 4");
    if (!s) return out;
    std::string names;
    int n = 0;
    while (s->step() == SQLITE_ROW) {
      if (++n == 4) {
        names += ", ...";
        break;
      }
      names += (names.empty() ? "" : ", ") + s->text(0);
    }
    if (!names.empty()) out += ", tables " + names;
    return out;
  }

  // Rolls back unless committed; the destructor never throws (a failing ROLLBACK is ignored: the
  // transaction is gone either way).
  class transaction {
   public:
    static store_result<transaction> begin(impl& s) {
      if (auto r = s.exec("BEGIN IMMEDIATE", "starting a write transaction"); !r) return tl::unexpected(r.error());
      return transaction(s);
    }
    transaction(transaction&& o) noexcept : s_(o.s_), active_(std::exchange(o.active_, false)) {}
    transaction(const transaction&) = delete;
    transaction& operator=(const transaction&) = delete;
    transaction& operator=(transaction&&) = delete;
    ~transaction() {
      if (active_ && !sqlite3_get_autocommit(s_->db.get())) sqlite3_exec(s_->db.get(), "ROLLBACK", nullptr, nullptr, nullptr);
    }
    store_result<void> commit() {
      auto r = s_->exec("COMMIT", "committing");
      // A failed COMMIT (e.g. SQLITE_BUSY) may leave the transaction open: the destructor rolls back.
      if (r || sqlite3_get_autocommit(s_->db.get())) active_ = false;
      return r;
    }

   private:
    explicit transaction(impl& s) noexcept : s_(&s), active_(true) {}
    impl* s_;
    bool active_;
  };

  // One read snapshot around several statements (the page and its total agree). Ends never throw.
  class read_scope {
   public:
    explicit read_scope(impl& s) noexcept : s_(&s) {
      if (sqlite3_get_autocommit(s.db.get())) owns_ = sqlite3_exec(s.db.get(), "BEGIN", nullptr, nullptr, nullptr) == SQLITE_OK;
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

  store_result<void> migrate() {
    for (const migration& m : k_migrations) {
      auto txn = transaction::begin(*this);
      if (!txn) return tl::unexpected(txn.error());
      auto version = inspect("");  // again under the write lock: another process may have migrated
      if (!version) return tl::unexpected(version.error());
      if (*version >= m.version) {
        if (auto r = txn->commit(); !r) return r;
        continue;
      }
      if (auto r = exec(m.sql, "migrating the schema to v" + std::to_string(m.version)); !r) return r;
      // Pragma values cannot be bound; both are compile-time integers.
      const std::string pragmas = "PRAGMA user_version = " + std::to_string(m.version) +
                                  "; PRAGMA application_id = " + std::to_string(k_application_id) + ";";
      if (auto r = exec(pragmas.c_str(), "recording the schema version"); !r) return r;
      if (auto r = txn->commit(); !r) return r;
    }
    return {};
  }

  // JSON → TEXT; invalid UTF-8 inside becomes U+FFFD instead of an exception.
  store_result<std::string> to_text(const nlohmann::json& j, std::string_view field) const {
    try {
      return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
    } catch (const nlohmann::json::exception& e) {
      return fail_here(store_error::kind::invalid_argument, std::string(field) + " cannot be serialised: " + e.what());
    }
  }

  // TEXT → JSON without exceptions: a row that is not JSON (hand-edited, disk damage) is named.
  store_result<nlohmann::json> parse_column(const stmt& s, int column, const char* row_kind, long long id,
                                            const char* field) const {
    nlohmann::json j;
    if (!s.is_null(column)) j = nlohmann::json::parse(s.raw_text(column), nullptr, /*allow_exceptions=*/false);
    if (s.is_null(column) || j.is_discarded())
      return fail_here(store_error::kind::storage, std::string(row_kind) + " " + std::to_string(id) + " is corrupt: its " +
                                                       field + " is not valid JSON; delete the row or restore a backup");
    return j;
  }

  store_result<identification_record> read_identification(const stmt& s) const {
    identification_record r;
    r.id = s.i64(0);
    r.created_utc = s.text(1);
    r.kind = s.text(2);
    auto hashes = parse_column(s, 3, "identification", r.id, "input_hashes");
    if (!hashes) return tl::unexpected(hashes.error());
    r.input_hashes = std::move(*hashes);
    r.backend = s.text(4);
    r.material = s.text(5);
    r.category = s.text(6);
    if (!s.is_null(7)) r.confidence = s.f64(7);
    auto result = parse_column(s, 8, "identification", r.id, "result");
    if (!result) return tl::unexpected(result.error());
    r.result = std::move(*result);
    auto timings = parse_column(s, 9, "identification", r.id, "timings_ms");
    if (!timings) return tl::unexpected(timings.error());
    r.timings_ms = std::move(*timings);
    return r;
  }

  store_result<calibration_record> read_calibration(const stmt& s) const {
    calibration_record r;
    r.id = s.i64(0);
    r.created_utc = s.text(1);
    r.name = s.text(2);
    r.k_m2 = s.f64(3);
    r.fingerprint = s.text(4);
    auto j = parse_column(s, 5, "calibration", r.id, "calibration");
    if (!j) return tl::unexpected(j.error());
    r.calibration = std::move(*j);
    return r;
  }

  store_result<bool> calibration_exists(long long id) {
    auto s = prepare("SELECT 1 FROM calibrations WHERE id = ?1");
    if (!s) return tl::unexpected(s.error());
    s->bind(1, id);
    const int rc = s->step();
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    return fail_sql("looking up a calibration", rc);
  }

  tl::unexpected<store_error> no_calibration(long long id) const {
    return fail_here(store_error::kind::not_found,
                     "no calibration with id " + std::to_string(id) + "; list the calibrations for the ids there are");
  }
};

namespace {

constexpr const char* k_identification_columns =
    "id, created_utc, kind, input_hashes, backend, material, category, confidence, result, timings_ms";
constexpr const char* k_calibration_columns = "id, created_utc, name, k_m2, fingerprint, calibration";

}  // namespace

// ---- history_store -------------------------------------------------------------------------------

history_store::history_store(std::unique_ptr<impl> p) noexcept : impl_(std::move(p)) {}
history_store::history_store(history_store&&) noexcept = default;
history_store& history_store::operator=(history_store&&) noexcept = default;
history_store::~history_store() = default;

store_result<history_store> history_store::open(const std::string& path) {
  if (path.empty())
    return fail(store_error::kind::invalid_argument, "daemon store: empty path; pass <data-dir>/daemon.sqlite or :memory:");
  auto p = std::make_unique<impl>();
  p->path = path;
  const bool memory = path == ":memory:";
  bool create = memory;
  if (!memory) {
    static constexpr std::string_view unchanged = "; the file was left unchanged";
    auto h = read_raw_header(path);
    if (!h) return tl::unexpected(h.error());
    create = !h->exists;
    if (h->exists && h->bytes > 0) {  // an empty file is an empty database
      if (!h->sqlite)
        return p->fail_here(store_error::kind::storage,
                            "the file is not an SQLite database; move it away or use another data directory" +
                                std::string(unchanged));
      if (h->application_id != 0 && h->application_id != k_application_id)
        return p->fail_here(store_error::kind::storage,
                            "the file is another application's SQLite database (application_id " + hex32(h->application_id) +
                                "), not a daemon store; move it away or use another data directory" + std::string(unchanged));
      std::error_code ec;
      const bool immutable = !std::filesystem::exists(path + "-wal", ec) && !ec && h->wal;
      auto c = immutable ? p->connect(file_uri(path, "mode=ro&immutable=1"), SQLITE_OPEN_READONLY | SQLITE_OPEN_URI,
                                      "opening read-only")
                         : p->connect(path, SQLITE_OPEN_READONLY, "opening read-only");
      if (!c) return tl::unexpected(c.error());
      if (auto v = p->inspect(unchanged); !v) return tl::unexpected(v.error());
    }
  }
  if (auto c = p->connect(path, SQLITE_OPEN_READWRITE | (create ? SQLITE_OPEN_CREATE : 0), "opening"); !c)
    return tl::unexpected(c.error());
  // Before the first write (journal_mode = WAL rewrites the header): the file may have been
  // replaced since the read-only look.
  if (auto v = p->inspect(""); !v) return tl::unexpected(v.error());
  {
    auto jm = p->prepare("PRAGMA journal_mode = WAL");
    if (!jm) return tl::unexpected(jm.error());
    if (const int rc = jm->step(); rc != SQLITE_ROW) return p->fail_sql("switching to WAL mode", rc);
  }
  if (auto r = p->exec("PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON;", "setting pragmas"); !r)
    return tl::unexpected(r.error());
  if (auto r = p->migrate(); !r) return tl::unexpected(r.error());
  return history_store(std::move(p));
}

store_result<long long> history_store::add_identification(identification_record r) {
  impl& m = *impl_;
  if (r.kind != "analyze" && r.kind != "identify")
    return m.fail_here(store_error::kind::invalid_argument,
                       "identification kind must be \"analyze\" or \"identify\" (got \"" + valid_utf8(r.kind) + "\")");
  if (r.confidence && !std::isfinite(*r.confidence))
    return m.fail_here(store_error::kind::invalid_argument, "identification confidence must be finite");
  if (r.created_utc.empty()) r.created_utc = utc_now();
  const std::string created = valid_utf8(r.created_utc), backend = valid_utf8(r.backend);
  const std::string material = valid_utf8(r.material), category = valid_utf8(r.category);
  auto hashes = m.to_text(r.input_hashes, "input_hashes");
  if (!hashes) return tl::unexpected(hashes.error());
  auto result = m.to_text(r.result, "result");
  if (!result) return tl::unexpected(result.error());
  auto timings = m.to_text(r.timings_ms, "timings_ms");
  if (!timings) return tl::unexpected(timings.error());

  auto txn = impl::transaction::begin(m);
  if (!txn) return tl::unexpected(txn.error());
  long long id = 0;
  {
    auto s = m.prepare(
        "INSERT INTO identifications(created_utc, kind, input_hashes, backend, material, category, confidence, result, "
        "timings_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)");
    if (!s) return tl::unexpected(s.error());
    s->bind(1, std::string_view(created)).bind(2, std::string_view(r.kind)).bind(3, std::string_view(*hashes));
    s->bind(4, std::string_view(backend)).bind(5, std::string_view(material)).bind(6, std::string_view(category));
    s->bind(7, r.confidence).bind(8, std::string_view(*result)).bind(9, std::string_view(*timings));
    if (const int rc = s->step(); rc != SQLITE_DONE) return m.fail_sql("storing an identification", rc);
    id = sqlite3_last_insert_rowid(m.db.get());
  }
  if (auto c = txn->commit(); !c) return tl::unexpected(c.error());
  return id;
}

store_result<identification_page> history_store::list_identifications(int limit, long long offset) const {
  impl& m = *impl_;
  if (limit < 1 || limit > max_page)
    return m.fail_here(store_error::kind::invalid_argument, "list_identifications: limit must be 1.." + std::to_string(max_page) +
                                                                " (got " + std::to_string(limit) + ")");
  if (offset < 0)
    return m.fail_here(store_error::kind::invalid_argument,
                       "list_identifications: offset must be 0 or more (got " + std::to_string(offset) + ")");
  const impl::read_scope scope(m);
  identification_page page;
  auto total = m.scalar("SELECT count(*) FROM identifications", "counting identifications");
  if (!total) return tl::unexpected(total.error());
  page.total = *total;
  static const std::string sql =
      std::string("SELECT ") + k_identification_columns + " FROM identifications ORDER BY id DESC LIMIT ?1 OFFSET ?2";
  auto s = m.prepare(sql.c_str());
  if (!s) return tl::unexpected(s.error());
  s->bind(1, (long long)limit).bind(2, offset);
  int rc;
  while ((rc = s->step()) == SQLITE_ROW) {
    auto r = m.read_identification(*s);
    if (!r) return tl::unexpected(r.error());
    page.items.push_back(std::move(*r));
  }
  if (rc != SQLITE_DONE) return m.fail_sql("listing identifications", rc);
  return page;
}

store_result<identification_record> history_store::get_identification(long long id) const {
  impl& m = *impl_;
  static const std::string sql = std::string("SELECT ") + k_identification_columns + " FROM identifications WHERE id = ?1";
  auto s = m.prepare(sql.c_str());
  if (!s) return tl::unexpected(s.error());
  s->bind(1, id);
  const int rc = s->step();
  if (rc == SQLITE_ROW) return m.read_identification(*s);
  if (rc == SQLITE_DONE)
    return m.fail_here(store_error::kind::not_found,
                       "no identification with id " + std::to_string(id) + "; list the history for the ids there are");
  return m.fail_sql("reading an identification", rc);
}

store_result<long long> history_store::add_calibration(calibration_record r) {
  impl& m = *impl_;
  if (!std::isfinite(r.k_m2))
    return m.fail_here(store_error::kind::invalid_argument, "calibration k_m2 must be finite");
  if (r.created_utc.empty()) r.created_utc = utc_now();
  const std::string created = valid_utf8(r.created_utc), name = valid_utf8(r.name), fingerprint = valid_utf8(r.fingerprint);
  auto json = m.to_text(r.calibration, "calibration");
  if (!json) return tl::unexpected(json.error());

  auto txn = impl::transaction::begin(m);
  if (!txn) return tl::unexpected(txn.error());
  long long id = 0;
  {
    auto s = m.prepare("INSERT INTO calibrations(created_utc, name, k_m2, fingerprint, calibration) VALUES (?1, ?2, ?3, ?4, ?5)");
    if (!s) return tl::unexpected(s.error());
    s->bind(1, std::string_view(created)).bind(2, std::string_view(name)).bind(3, r.k_m2);
    s->bind(4, std::string_view(fingerprint)).bind(5, std::string_view(*json));
    if (const int rc = s->step(); rc != SQLITE_DONE) return m.fail_sql("storing a calibration", rc);
    id = sqlite3_last_insert_rowid(m.db.get());
  }
  if (auto c = txn->commit(); !c) return tl::unexpected(c.error());
  return id;
}

store_result<std::vector<calibration_record>> history_store::list_calibrations() const {
  impl& m = *impl_;
  static const std::string sql = std::string("SELECT ") + k_calibration_columns + " FROM calibrations ORDER BY id";
  auto s = m.prepare(sql.c_str());
  if (!s) return tl::unexpected(s.error());
  std::vector<calibration_record> out;
  int rc;
  while ((rc = s->step()) == SQLITE_ROW) {
    auto r = m.read_calibration(*s);
    if (!r) return tl::unexpected(r.error());
    out.push_back(std::move(*r));
  }
  if (rc != SQLITE_DONE) return m.fail_sql("listing calibrations", rc);
  return out;
}

store_result<calibration_record> history_store::get_calibration(long long id) const {
  impl& m = *impl_;
  static const std::string sql = std::string("SELECT ") + k_calibration_columns + " FROM calibrations WHERE id = ?1";
  auto s = m.prepare(sql.c_str());
  if (!s) return tl::unexpected(s.error());
  s->bind(1, id);
  const int rc = s->step();
  if (rc == SQLITE_ROW) return m.read_calibration(*s);
  if (rc == SQLITE_DONE) return m.no_calibration(id);
  return m.fail_sql("reading a calibration", rc);
}

store_result<void> history_store::set_active_calibration(long long id) {
  impl& m = *impl_;
  auto txn = impl::transaction::begin(m);
  if (!txn) return tl::unexpected(txn.error());
  auto exists = m.calibration_exists(id);
  if (!exists) return tl::unexpected(exists.error());
  if (!*exists) return m.no_calibration(id);
  {
    auto s = m.prepare(
        "INSERT INTO active_calibration(only, calibration_id) VALUES (1, ?1) "
        "ON CONFLICT(only) DO UPDATE SET calibration_id = excluded.calibration_id");
    if (!s) return tl::unexpected(s.error());
    s->bind(1, id);
    if (const int rc = s->step(); rc != SQLITE_DONE) return m.fail_sql("setting the active calibration", rc);
  }
  return txn->commit();
}

store_result<void> history_store::clear_active_calibration() {
  impl& m = *impl_;
  auto txn = impl::transaction::begin(m);
  if (!txn) return tl::unexpected(txn.error());
  if (auto r = m.exec("DELETE FROM active_calibration", "clearing the active calibration"); !r) return r;
  return txn->commit();
}

store_result<std::optional<long long>> history_store::active_calibration() const {
  impl& m = *impl_;
  auto s = m.prepare("SELECT calibration_id FROM active_calibration WHERE only = 1");
  if (!s) return tl::unexpected(s.error());
  const int rc = s->step();
  if (rc == SQLITE_ROW) return std::optional<long long>(s->i64(0));
  if (rc == SQLITE_DONE) return std::optional<long long>();
  return m.fail_sql("reading the active calibration", rc);
}

store_result<void> history_store::remove_calibration(long long id) {
  impl& m = *impl_;
  auto txn = impl::transaction::begin(m);
  if (!txn) return tl::unexpected(txn.error());
  {
    // The foreign key cascades too; saying it here keeps "active" right even on a connection
    // where foreign keys were off.
    auto a = m.prepare("DELETE FROM active_calibration WHERE calibration_id = ?1");
    if (!a) return tl::unexpected(a.error());
    a->bind(1, id);
    if (const int rc = a->step(); rc != SQLITE_DONE) return m.fail_sql("clearing the active calibration", rc);
  }
  {
    auto s = m.prepare("DELETE FROM calibrations WHERE id = ?1");
    if (!s) return tl::unexpected(s.error());
    s->bind(1, id);
    if (const int rc = s->step(); rc != SQLITE_DONE) return m.fail_sql("removing a calibration", rc);
  }
  if (sqlite3_changes(m.db.get()) == 0) return m.no_calibration(id);  // the guard rolls back
  return txn->commit();
}

}  // namespace llmaterial::daemon
