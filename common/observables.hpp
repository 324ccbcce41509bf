#pragma once
// The sampled observables of a run (DESIGN.md §4): one value of each scalar per sample, plus the
// velocity profile, and their HDF5 layout (H5MD /observables/<name>/{step,time,value}).
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "parameters.hpp"

namespace granflow {

struct ObservableInfo {
  const char* name;
  const char* unit;  // in reduced units (D, m, k_n); "1" = dimensionless
  const char* meaning;
};

// The scalar observables, in the order of ObservableSeries::values.
const std::vector<ObservableInfo>& observable_catalogue();
// Index of a scalar observable by name; throws std::out_of_range for an unknown name.
std::size_t observable_index(const std::string& name);

struct ObservableSeries {
  std::vector<std::int64_t> step;
  std::vector<double> time;    // step * dt
  std::vector<double> strain;  // shear strain since shear began (nominal gdot times time)
  std::vector<std::vector<double>> values;  // [observable][sample]
  int profile_bins = 0;
  std::vector<double> velocity_profile;     // [sample][bin], row-major: mean v_x per bin of y

  ObservableSeries();
  std::size_t samples() const { return step.size(); }
  const std::vector<double>& operator[](const std::string& name) const { return values[observable_index(name)]; }
  // Appends one sample: scalars in catalogue order, and the profile (profile_bins values).
  void append(std::int64_t s, double t, double eps, const std::vector<double>& scalars,
              const std::vector<double>& profile);
  void reserve(std::size_t samples);
  // Appends every sample of `more`, which has the same profile bins.
  void append(const ObservableSeries& more);
};

namespace h5 { class File; }
// Reads /observables/<name>/value and /observables/strain/{step,time,value} of an H5MD file (the
// layout of docs/STORAGE.md); throws IoError naming the file and the missing or malformed dataset.
ObservableSeries read_observables(const h5::File& f);

}  // namespace granflow
