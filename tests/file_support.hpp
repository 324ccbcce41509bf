#pragma once
// File-level helpers of the storage tests: a small file-size limit, which pages of a file are in
// the page cache, a flipped bit, and where a chunk of an HDF5 dataset lies.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/mman.h>
#include <sys/resource.h>

#include <csignal>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace granflow::testing {

// Flips the bits of `mask` (bit 4 unless told) in the byte at offset `at` of `file`.
inline void corrupt_byte(const std::filesystem::path& file, std::uintmax_t at, unsigned char mask = 0x10) {
  std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(static_cast<std::streamoff>(at));
  char c = 0;
  f.read(&c, 1);
  c = static_cast<char>(c ^ mask);
  f.seekp(static_cast<std::streamoff>(at));
  f.write(&c, 1);
  EXPECT_TRUE(f.good()) << file;
}

// The file offset of the first chunk of a chunked dataset (HADDR_UNDEF when it has none).
inline haddr_t first_chunk_address(const std::filesystem::path& file, const std::string& dataset) {
  haddr_t address = HADDR_UNDEF;
  const hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const hid_t ds = H5Dopen2(f, dataset.c_str(), H5P_DEFAULT);
  hsize_t offset[3] = {0, 0, 0}, size = 0;
  unsigned filters = 0;
  EXPECT_GE(H5Dget_chunk_info_by_coord(ds, offset, &filters, &address, &size), 0) << file << " " << dataset;
  H5Dclose(ds);
  H5Fclose(f);
  return address;
}

// Removes the root's checksum kind attribute from `segment` (damage, while its datasets keep
// their checksums).
inline void remove_checksum_kind(const std::filesystem::path& segment) {
  const hid_t f = H5Fopen(segment.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(f, 0) << segment;
  EXPECT_GE(H5Adelete(f, "granflow_checksum_kind"), 0) << segment;
  H5Fclose(f);
}

// Makes `segment` look as one sealed before checksums: the root's checksum kind and every
// dataset's checksum removed (removing the kind alone is damage, since the datasets keep theirs).
inline void strip_checksums(const std::filesystem::path& segment) {
  const hid_t f = H5Fopen(segment.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(f, 0) << segment;
  const auto strip = [](hid_t obj, const char* name, const H5O_info_t* info, void*) -> herr_t {
    if (info->type == H5O_TYPE_DATASET && H5Aexists_by_name(obj, name, "granflow_checksum", H5P_DEFAULT) > 0)
      H5Adelete_by_name(obj, name, "granflow_checksum", H5P_DEFAULT);
    return 0;
  };
  EXPECT_GE(H5Ovisit2(f, H5_INDEX_NAME, H5_ITER_NATIVE, strip, nullptr, H5O_INFO_BASIC), 0);
  if (H5Aexists(f, "granflow_checksum_kind") > 0) {
    EXPECT_GE(H5Adelete(f, "granflow_checksum_kind"), 0);
  }
  H5Fclose(f);
}

// Writes past `bytes` fail (EFBIG) in this process while it lives; SIGXFSZ is ignored meanwhile.
class SmallFileLimit {
 public:
  explicit SmallFileLimit(std::size_t bytes) : signal_(std::signal(SIGXFSZ, SIG_IGN)) {
    EXPECT_EQ(getrlimit(RLIMIT_FSIZE, &before_), 0);
    rlimit small = before_;
    small.rlim_cur = bytes;
    EXPECT_EQ(setrlimit(RLIMIT_FSIZE, &small), 0);
  }
  ~SmallFileLimit() {
    setrlimit(RLIMIT_FSIZE, &before_);
    std::signal(SIGXFSZ, signal_);
  }
  SmallFileLimit(const SmallFileLimit&) = delete;
  SmallFileLimit& operator=(const SmallFileLimit&) = delete;

 private:
  rlimit before_{};
  void (*signal_)(int);
};

// Whether each 4 KiB page of the file open as `fd`, over its first `bytes`, is in the page cache.
inline std::vector<bool> pages_in_cache(int fd, std::size_t bytes) {
  constexpr std::size_t kPage = 4096;
  std::vector<unsigned char> in((bytes + kPage - 1) / kPage);
  void* map = ::mmap(nullptr, bytes, PROT_READ, MAP_SHARED, fd, 0);
  EXPECT_NE(map, MAP_FAILED);
  if (map == MAP_FAILED) return std::vector<bool>(in.size(), false);
  EXPECT_EQ(::mincore(map, bytes, in.data()), 0);
  ::munmap(map, bytes);
  std::vector<bool> v;
  for (unsigned char c : in) v.push_back((c & 1) != 0);
  return v;
}

}  // namespace granflow::testing
