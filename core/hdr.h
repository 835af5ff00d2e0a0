#pragma once
// The one HDR merge of exposure brackets, for the capture sequencer and the simulator.
//
// Rule: per sample, the sum of the unsaturated brackets' values over the sum of their
// exposures, scaled to the reference exposure: value = t_ref · Σ_b v_b / Σ_b t_b over the
// brackets with v_b < saturation; where every bracket is saturated, the shortest one's value
// scaled (v_short · t_ref / t_short). For a linear sensor each bracket estimates the same
// radiance r = v_b / t_b, and with shot noise (var v_b ∝ v_b = r·t_b) the minimum-variance
// unbiased combination weights each estimate by t_b — which is this sum: it counts every
// photon collected below saturation, as one long exposure of Σ t_b would. It replaces the
// two rules used before (the capture's hat-weighted mean, a heuristic for non-linear camera
// curves that down-weights the brightest, least noisy unsaturated samples; the simulator's
// "longest unsaturated bracket", which throws the shorter brackets' photons away).
// docs/capture.md, "The sequence", states it for users.

#include <vector>

#include "core/image.h"

namespace photorig::core {

// Samples at or above this (sensor units, 1.0 = saturation) are left out of a merge by
// default: clear of the clipped level even with the sensor's noise at full scale.
inline constexpr double kDefaultHdrSaturation = 0.98;

// brackets: images of the same size, linear, 1.0 = saturation; exposures_us: one per bracket,
// > 0; reference: index of the exposure the result is scaled to; saturation in (0, 1].
// One bracket is returned scaled to the reference (unchanged when it is the reference).
Image MergeHdr(const std::vector<Image>& brackets, const std::vector<double>& exposures_us, int reference,
               double saturation);

}  // namespace photorig::core
