// Validation of the vibration parameters.
#include "tribo/dem/vibration.hpp"

#include <sstream>

namespace tribo::dem {

std::string Vibration::Validate(const std::string& name) const {
  std::ostringstream out;
  if (!(amplitude_m >= 0.0) || !std::isfinite(amplitude_m))
    out << name << ".amplitude_m must be >= 0; got " << amplitude_m;
  else if (!(frequency_Hz > 0.0) || !std::isfinite(frequency_Hz))
    out << name << ".frequency_Hz must be > 0; got " << frequency_Hz;
  return out.str();
}

}  // namespace tribo::dem
