// WallContamination's count of the impacts each wall patch has taken
// (DESIGN.md 2.6), and the factor on Delta phi it fixes for a wall contact.
//
// The DEM (at a wall contact's first commit) and the reduced replay (at an
// event flagged ChargeRecord::kNewImpact) both call CountWallImpact.
#pragma once

#include "tribo/dem/charge_mechanisms.hpp"

namespace tribo::dem {

// The factor on V_c / delta_c of a wall contact that begins on a patch which
// has taken `patch_impacts` experiment impacts before it; then counts the
// contact's own impact into `patch_impacts`, as alpha experiment impacts
// (each simulated impact stands for alpha of experiment time).
inline double CountWallImpact(const ChargeMechanisms& mechanisms, double& patch_impacts, double acceleration) {
  const double factor = mechanisms.WallPotentialFactor(patch_impacts);
  patch_impacts += acceleration;
  return factor;
}

}  // namespace tribo::dem
