#include "integrator.hpp"

#include "periodic.hpp"

namespace granflow {

void place_wall_grains(SimState& s) {
  Grains& g = s.grains;
  for (int w = 0; w < 2; ++w) {
    const Wall& wall = s.walls[w];
    const std::int64_t first = s.bulk_count + static_cast<std::int64_t>(w) * s.wall_count;
    for (std::int64_t q = 0; q < s.wall_count; ++q) {
      const std::size_t k = static_cast<std::size_t>(first + q);
      const std::size_t o = static_cast<std::size_t>(w * s.wall_count + q);
      double x = s.wall_dx[o] + wall.x_shift;
      std::int32_t image = 0;
      wrap_x(x, image, s.lx);
      g.x[k] = x;
      g.y[k] = wall.y + s.wall_dy[o];
      g.vx[k] = wall.vx;
      g.vy[k] = wall.vy;
      g.w[k] = 0.0;
    }
  }
}

void initialize_forces(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin) {
  place_wall_grains(s);
  rebuild_pairs(s.grains, s.bulk_count, s.lx, skin, s.pairs);
  attach_workspace(s, law, ws);
  compute_forces(s, law, ws, false);
  for (Wall& wall : s.walls) wall.damping_force_y = -wall.damping * wall.vy;
}

StepResult advance(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin, bool details) {
  Grains& g = s.grains;
  const double dt = law.dt, half = 0.5 * dt;
  const std::int64_t nb = s.bulk_count;
  const double lx = s.lx;
  const double limit2 = 0.25 * skin * skin;  // rebuild once anything moved skin/2
  const double* inv_m = ws.inverse_mass.data();
  const double* inv_inertia = ws.inverse_inertia.data();
  const double* x_at_build = s.pairs.x_at_build.data();
  const double* y_at_build = s.pairs.y_at_build.data();
  StepResult result;

  // First half-kick and drift of the bulk grains, and the skin check.
  bool moved_too_far = false;
#pragma omp parallel for schedule(static) reduction(|| : moved_too_far)
  for (std::int64_t k = 0; k < nb; ++k) {
    g.vx[k] += g.fx[k] * inv_m[k] * half;
    g.vy[k] += g.fy[k] * inv_m[k] * half;
    g.w[k] += g.torque[k] * inv_inertia[k] * half;
    g.x[k] += g.vx[k] * dt;
    g.y[k] += g.vy[k] * dt;
    wrap_x(g.x[k], g.image[k], lx);
    const double dx = minimum_image(g.x[k] - x_at_build[k], lx), dy = g.y[k] - y_at_build[k];
    if (!(dx * dx + dy * dy <= limit2)) moved_too_far = true;  // NaN too: the rebuild reports it
  }
  // Walls: y under the bulk, the imposed force and damping; x at the imposed velocity.
  for (Wall& wall : s.walls) {
    wall.vy += (wall.force_y + wall.force_ext_y + wall.damping_force_y) / wall.mass * half;
    wall.y += wall.vy * dt;
    wall.x_shift += wall.vx * dt;
    std::int32_t image = 0;
    wrap_x(wall.x_shift, image, lx);
  }
  place_wall_grains(s);
  for (std::size_t k = static_cast<std::size_t>(nb); k < g.size() && !moved_too_far; ++k) {
    const double dx = minimum_image(g.x[k] - x_at_build[k], lx), dy = g.y[k] - y_at_build[k];
    if (!(dx * dx + dy * dy <= limit2)) moved_too_far = true;
  }

  if (moved_too_far) {
    rebuild_pairs(g, s.bulk_count, lx, skin, s.pairs);
    attach_workspace(s, law, ws);
    result.rebuilt = true;
  }
  result.forces = compute_forces(s, law, ws, details, half);  // with the bulk grains' second half-kick

  for (Wall& wall : s.walls) {
    wall.damping_force_y = -wall.damping * wall.vy;
    result.wall_damping_power += wall.damping * wall.vy * wall.vy;
    // The x driving force keeps the wall at vx against the bulk's force: F_drive = -force_x.
    result.external_power += wall.force_ext_y * wall.vy - wall.force_x * wall.vx;
  }

  // Second half-kick of the walls (the bulk grains had theirs in compute_forces).
  for (Wall& wall : s.walls) wall.vy += (wall.force_y + wall.force_ext_y + wall.damping_force_y) / wall.mass * half;
  place_wall_grains(s);
  ++s.protocol.step;
  return result;
}

}  // namespace granflow
