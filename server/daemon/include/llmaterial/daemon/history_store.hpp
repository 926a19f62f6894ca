#pragma once
/// The daemon's own SQLite file (`<data-dir>/daemon.sqlite`): the history of analyses and
/// identifications, and the stored calibrations with the one that is active. WAL mode with
/// synchronous=NORMAL; every write is one transaction (a crash or kill -9 mid-write leaves the last
/// committed state); schema migrations by `PRAGMA user_version`, the file tagged by
/// `PRAGMA application_id` so another application's database is recognised and refused.
/// Opening never modifies a file that is not this store: the header is read raw, then the file is
/// inspected on a read-only connection, and only a fresh or own file is opened read-write.
/// Schema v1: identifications, calibrations (indexed by fingerprint), active_calibration (one row,
/// cascades away with its calibration). JSON values are stored as TEXT.
/// Strings: every string is stored and returned as valid UTF-8 — each byte of an invalid sequence
/// becomes U+FFFD (EF BF BD) on the way in and on the way out, and JSON values are serialised with
/// nlohmann's `error_handler_t::replace` — so a bad upload name or LLM answer can never make a later
/// read, or the JSON dump of what it returned, fail.
/// Not thread-safe: one owner (the daemon runs it on one serial executor). Several stores (in this
/// or other processes) may open the same file; each sees the others' commits.
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <tl/expected.hpp>

namespace llmaterial::daemon {

/// Why a history_store call failed; `message` starts "daemon store <path>: " and says what to do.
struct store_error {
  /// storage: SQLite failure, a file that is not this store (another application's, newer schema,
  /// not SQLite) or a corrupt row (named by id); not_found: no such id; invalid_argument: bad input.
  enum class kind { storage, not_found, invalid_argument } what = kind::storage;
  std::string message;
};

/// The result of a history_store call.
template <class T>
using store_result = tl::expected<T, store_error>;

/// One analysis or identification as the daemon answered it.
struct identification_record {
  long long id = 0;                 ///< assigned by add_identification (ignored there)
  std::string created_utc;          ///< "2026-12-17T10:11:12Z"; assigned (now, UTC) when empty
  std::string kind;                 ///< "analyze" | "identify"
  nlohmann::json input_hashes;      ///< {"capture": "<sha256 hex>", "config": ..., "background": ..., "geometry": ...}
  std::string backend;              ///< "builtin" | "ollama" | "openai" | "" (analyze)
  std::string material, category;   ///< "" for analyze
  std::optional<double> confidence; ///< finite when present
  nlohmann::json result;            ///< the whole response JSON (analysis or identification)
  nlohmann::json timings_ms;        ///< {"decode": 1.2, "dsp": ..., "retrieval": ..., "reasoning": ..., "total": ...} in ms
};

/// One page of the history, newest first.
struct identification_page {
  std::vector<identification_record> items;
  long long total = 0;  ///< all rows in the history, not only this page
};

/// One stored calibration.
struct calibration_record {
  long long id = 0;            ///< assigned by add_calibration (ignored there)
  std::string created_utc;     ///< assigned (now, UTC) when empty
  std::string name;            ///< e.g. the uploaded file name or "demo sphere"
  double k_m2 = 0;             ///< the calibration constant in m²; must be finite
  std::string fingerprint;     ///< the radar config fingerprint it holds for
  nlohmann::json calibration;  ///< the calibration JSON as the pipeline writes it
};

/// The daemon's history and calibration store; owns one SQLite connection. Movable, not copyable;
/// a moved-from store may only be destroyed or assigned to. Not thread-safe (one serial executor).
class history_store {
 public:
  /// Largest page list_identifications returns.
  static constexpr int max_page = 1000;

  /// Opens or creates the store at `path` (":memory:" for tests): WAL, synchronous=NORMAL,
  /// foreign keys, busy_timeout 5 s, schema migrated by user_version (each step one transaction).
  /// A file that is not this store — not SQLite, another application's database, a newer schema —
  /// is refused before any read-write connection exists, so its bytes stay as they were and no
  /// -wal/-shm file is created beside it. Errors: storage (each names the file and what to do),
  /// invalid_argument (empty path).
  static store_result<history_store> open(const std::string& path);
  /// Moves the connection; the source is left empty.
  history_store(history_store&&) noexcept;
  /// Closes this store's connection and takes the other's.
  history_store& operator=(history_store&&) noexcept;
  /// Closes the connection (statements first); never throws.
  ~history_store();

  /// Appends a record (one transaction) and returns its id. `id` is ignored; an empty created_utc
  /// becomes now. Errors: invalid_argument (kind not "analyze"/"identify", non-finite confidence,
  /// a JSON value that cannot be serialised), storage.
  store_result<long long> add_identification(identification_record r);
  /// `limit` records starting `offset` records from the newest, newest (highest id) first, with the
  /// total row count, read in one snapshot. Errors: invalid_argument (limit outside 1..max_page,
  /// offset < 0), storage (also a corrupt row, naming its id).
  store_result<identification_page> list_identifications(int limit, long long offset) const;
  /// One record. Errors: not_found (naming the id), storage (a corrupt row, naming its id).
  store_result<identification_record> get_identification(long long id) const;

  /// Stores a calibration (one transaction) and returns its id; ids are never reused.
  /// Errors: invalid_argument (non-finite k_m2, unserialisable JSON), storage.
  store_result<long long> add_calibration(calibration_record r);
  /// Every calibration in id order. Errors: storage (also a corrupt row, naming its id).
  store_result<std::vector<calibration_record>> list_calibrations() const;
  /// One calibration. Errors: not_found (naming the id), storage.
  store_result<calibration_record> get_calibration(long long id) const;
  /// Makes `id` the active calibration; persisted (survives reopening). Errors: not_found, storage.
  store_result<void> set_active_calibration(long long id);
  /// Leaves no calibration active (a no-op when none is). Errors: storage.
  store_result<void> clear_active_calibration();
  /// The active calibration's id, or nullopt when none is active. Errors: storage.
  store_result<std::optional<long long>> active_calibration() const;
  /// Deletes a calibration (one transaction); deleting the active one clears "active".
  /// Errors: not_found, storage.
  store_result<void> remove_calibration(long long id);

 private:
  struct impl;
  explicit history_store(std::unique_ptr<impl> p) noexcept;
  std::unique_ptr<impl> impl_;
};

}  // namespace llmaterial::daemon
