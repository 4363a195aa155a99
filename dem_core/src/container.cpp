// Validation of the cylinder geometry.
#include "tribo/dem/container.hpp"

#include <cmath>
#include <sstream>

namespace tribo::dem {

std::string CylinderContainer::Validate(const std::string& name) const {
  std::ostringstream out;
  if (!(radius_m > 0.0) || !std::isfinite(radius_m))
    out << name << ".radius_m must be > 0; got " << radius_m;
  else if (!(height_m > 0.0) || !std::isfinite(height_m))
    out << name << ".height_m must be > 0; got " << height_m;
  return out.str();
}

}  // namespace tribo::dem
