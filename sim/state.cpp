#include "state.hpp"

namespace granflow {

const char* stage_name(Stage s) {
  switch (s) {
    case Stage::kGas: return "gas";
    case Stage::kCompaction: return "compaction";
    case Stage::kPreStrain: return "pre-strain";
    case Stage::kProduction: return "production";
    case Stage::kFinished: return "finished";
  }
  return "unknown";
}

void Grains::resize(std::size_t n) {
  for (auto* v : {&x, &y, &vx, &vy, &w, &fx, &fy, &torque, &radius, &mass}) v->assign(n, 0.0);
  image.assign(n, 0);
}

}  // namespace granflow
