#include "fuzz_support.hpp"

#include <hdf5.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <set>
#include <typeinfo>

#include "error.hpp"

namespace fs = std::filesystem;

namespace granflow::fuzz {

namespace {

struct Scratch {
  fs::path dir;
  Scratch() {
    const char* tmp = std::getenv("TMPDIR");
    std::string templ = (fs::path(tmp && *tmp ? tmp : "/tmp") / "granflow-fuzz-XXXXXX").string();
    if (!::mkdtemp(templ.data())) {
      std::perror("granflow fuzz: mkdtemp");
      std::abort();
    }
    dir = templ;
  }
  ~Scratch() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

// HDF5 objects open in any file (files, groups, datasets, named datatypes, attributes).
ssize_t open_hdf5_objects() { return H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL); }

class NullBuffer : public std::streambuf {
 protected:
  int overflow(int c) override { return c == traits_type::eof() ? 0 : c; }
  std::streamsize xsputn(const char*, std::streamsize n) override { return n; }
};
NullBuffer null_buffer;

}  // namespace

const fs::path& scratch() {
  static const Scratch s;
  return s.dir;
}

fs::path fixture_run(const std::string& name) {
  static std::set<std::string> made;
  const fs::path dir = scratch() / name;
  if (made.insert(name).second) {
    std::error_code ec;
    fs::copy(fs::path(GRANFLOW_FUZZ_FIXTURES) / "run", dir, fs::copy_options::recursive, ec);
    if (ec) {
      std::fprintf(stderr, "granflow fuzz: cannot copy the fixture run to %s: %s\n", dir.c_str(), ec.message().c_str());
      std::abort();
    }
  }
  return dir;
}

void write_file(const fs::path& file, const std::uint8_t* data, std::size_t size) {
  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  out.close();
  if (!out) {
    std::fprintf(stderr, "granflow fuzz: cannot write %s\n", file.c_str());
    std::abort();
  }
}

void expect_clean_rejection(const char* target, const std::function<void()>& body) {
  static const bool hdf5_set_up = [] {
    H5open();
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // as common/h5.cpp: errors are reported by us
    // Keep freed blocks on HDF5's free lists without limit: each file open allocates a fresh
    // metadata cache of about a megabyte, which the default limits hand back to the system at
    // every close, so that most of an input's time went to faulting in new pages.
    H5set_free_list_limits(-1, -1, -1, -1, -1, -1);
    return true;
  }();
  (void)hdf5_set_up;
  const ssize_t before = open_hdf5_objects();
  static const bool verbose = std::getenv("GRANFLOW_FUZZ_VERBOSE") != nullptr;
  try {
    body();
  } catch (const InputError& e) {
    if (verbose) std::fprintf(stderr, "%s: InputError: %s\n", target, e.what());
  } catch (const IoError& e) {
    if (verbose) std::fprintf(stderr, "%s: IoError: %s\n", target, e.what());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: BUG: a %s escaped the reader (expected InputError or IoError): %s\n", target,
                 typeid(e).name(), e.what());
    std::abort();
  } catch (...) {
    std::fprintf(stderr, "%s: BUG: a non-standard exception escaped the reader\n", target);
    std::abort();
  }
  const ssize_t after = open_hdf5_objects();
  if (after != before) {
    std::fprintf(stderr, "%s: BUG: %zd HDF5 objects open before the input, %zd after (a handle leak)\n", target, before,
                 after);
    std::abort();
  }
}

QuietStdStreams::QuietStdStreams() : out_(std::cout.rdbuf(&null_buffer)), err_(std::cerr.rdbuf(&null_buffer)) {}
QuietStdStreams::~QuietStdStreams() {
  std::cout.rdbuf(out_);
  std::cerr.rdbuf(err_);
}

}  // namespace granflow::fuzz
