// Vertical sinusoidal vibration of the container, z_c(t) = A sin(omega t),
// applied in the container frame as the pseudo-acceleration of paper eq. 1.
#pragma once

#include <cmath>
#include <string>

#include "tribo/dem/types.hpp"

namespace tribo::dem {

struct Vibration {
  double amplitude_m = 1.5e-3;  // A, >= 0
  double frequency_Hz = 20.0;   // f = omega / (2 pi), > 0

  double AngularFrequency_rad_per_s() const { return 2.0 * kPi * frequency_Hz; }

  // Gamma = A omega^2 / g, the dimensionless vibration intensity.
  double Intensity(double gravity_m_per_s2) const {
    const double w = AngularFrequency_rad_per_s();
    return amplitude_m * w * w / gravity_m_per_s2;
  }

  // In the frame moving with the container every particle feels -m d2z_c/dt2,
  // i.e. +A omega^2 sin(omega t) along +z (t from the start of vibration).
  double FrameAcceleration_m_per_s2(double vibration_time_s) const {
    const double w = AngularFrequency_rad_per_s();
    return amplitude_m * w * w * std::sin(w * vibration_time_s);
  }

  // Container velocity dz_c/dt in the lab frame (to convert velocities).
  double ContainerVelocity_m_per_s(double vibration_time_s) const {
    const double w = AngularFrequency_rad_per_s();
    return amplitude_m * w * std::cos(w * vibration_time_s);
  }

  std::string Validate(const std::string& name) const;
};

}  // namespace tribo::dem
