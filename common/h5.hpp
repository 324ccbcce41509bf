#pragma once
// A thin RAII layer over the HDF5 C API. Every call is checked; a failure becomes an IoError
// naming the file and the object, and HDF5's own error stack printing is switched off.
#include <hdf5.h>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace granflow::h5 {

// Owns one hid_t and closes it with the right H5*close.
class Handle {
 public:
  Handle() = default;
  explicit Handle(hid_t id) : id_(id) {}
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle(Handle&& o) noexcept : id_(o.id_) { o.id_ = H5I_INVALID_HID; }
  Handle& operator=(Handle&& o) noexcept;
  ~Handle() { close(); }
  hid_t id() const { return id_; }
  void close();  // unchecked: for destructors and error paths
  hid_t release() {
    const hid_t id = id_;
    id_ = H5I_INVALID_HID;
    return id;
  }

 private:
  hid_t id_ = H5I_INVALID_HID;
};

// The value HDF5_VDS_PREFIX had when the program started: it is removed from the environment
// before HDF5 starts, which reads it once (common/h5.cpp); nullopt if it was not set.
std::optional<std::string> dropped_vds_prefix();

// HDF5 prints its error stack to stderr unless told not to, and a thread-safe libhdf5 keeps that
// setting per thread: call this in every thread that calls HDF5 besides the main one (errors are
// reported as IoError, with the system's reason taken from the stack).
void quiet_errors_in_this_thread();

// A failed call (id or status < 0) throws IoError "HDF5: cannot <what> in '<file>'", with the
// system's reason where HDF5 has one ("No space left on device"); the rest pass through.
hid_t check(hid_t id, const std::string& what, const std::string& file);
void check_status(herr_t status, const std::string& what, const std::string& file);

class File {
 public:
  // Truncates. With page_aligned_from > 0, every object of at least that many bytes (a chunk)
  // starts at a multiple of 4096 bytes in the file (H5Pset_alignment).
  static File create(const std::filesystem::path& path, hsize_t page_aligned_from = 0);
  static File open_read(const std::filesystem::path& path);
  hid_t id() const { return h_.id(); }
  const std::string& path() const { return path_; }
  void flush();
  void close();  // checked: a failure (a full disk) throws

 private:
  Handle h_;
  std::string path_;
};

// Groups and datasets are addressed by absolute paths inside a file.
void create_group(const File& f, const std::string& path);
bool exists(const File& f, const std::string& path);

void write(const File& f, const std::string& path, std::span<const double> v);
void write(const File& f, const std::string& path, std::span<const std::int64_t> v);
void write(const File& f, const std::string& path, std::span<const std::int32_t> v);
// Row-major rows x cols.
void write_matrix(const File& f, const std::string& path, const std::vector<double>& v, std::size_t rows,
                  std::size_t cols);
void write_scalar(const File& f, const std::string& path, double x);
void write_scalar(const File& f, const std::string& path, std::int64_t x);
void write_string(const File& f, const std::string& path, const std::string& s);
void hard_link(const File& f, const std::string& target, const std::string& link);

void set_attribute(const File& f, const std::string& object, const std::string& name, const std::string& value);
void set_attribute(const File& f, const std::string& object, const std::string& name, double value);
void set_attribute(const File& f, const std::string& object, const std::string& name, std::int64_t value);
void set_attribute(const File& f, const std::string& object, const std::string& name, std::uint64_t value);
void set_attribute(const File& f, const std::string& object, const std::string& name,
                   const std::vector<std::uint64_t>& values);
void set_attribute(const File& f, const std::string& object, const std::string& name,
                   const std::vector<std::string>& values);
void set_attribute(const File& f, const std::string& object, const std::string& name, const std::vector<int>& values);

// The shape of a dataset (its extent in each dimension).
std::vector<hsize_t> extent(const File& f, const std::string& path);
// Readers check the stored type class and rank and name the file and path on any mismatch.
std::vector<double> read_doubles(const File& f, const std::string& path);
std::vector<std::int64_t> read_int64s(const File& f, const std::string& path);
std::vector<std::int32_t> read_int32s(const File& f, const std::string& path);
// Returns the row-major data and sets rows, cols.
std::vector<double> read_matrix(const File& f, const std::string& path, std::size_t& rows, std::size_t& cols);
double read_scalar_double(const File& f, const std::string& path);
std::int64_t read_scalar_int64(const File& f, const std::string& path);
std::string read_string(const File& f, const std::string& path);
std::string read_string_attribute(const File& f, const std::string& object, const std::string& name);
// The block [start, start + count) of a double dataset, row-major. Its rank and extent are checked
// first (InputError naming them: HDF5 reads as many entries as the dataset has dimensions).
// `access`: a dataset access list (e.g. one without chunk cache), or H5P_DEFAULT.
std::vector<double> read_block(const File& f, const std::string& path, const std::vector<hsize_t>& start,
                               const std::vector<hsize_t>& count, hid_t access = H5P_DEFAULT);

}  // namespace granflow::h5
