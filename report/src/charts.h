// The report's charts, drawn with Cairo as SVG documents.
#pragma once

#include <string>

#include "pthead/report/report.h"

namespace pthead::report {

// The colour of view k, as 0..1 red, green and blue (a ten-colour palette
// that repeats).
struct Colour {
  double r, g, b;
};
Colour ViewColour(size_t k);

// Every residual (measured - predicted) of every view, coloured by view,
// with a circle at the overall RMS.
std::string ResidualScatterSvg(const Report& report);
// Each view's RMS as a bar, the overall RMS as a line, and a verification's
// expected RMS as a mark on each bar.
std::string RmsBarsSvg(const Report& report);
// The projection uncertainty over the image (report.uncertainty) as a
// colour map, with every view's corners on it (where the views covered the
// image) and a colour scale; empty without a map.
std::string UncertaintyMapSvg(const Report& report);
// The pointing uncertainty over the pan-tilt range (report.pointing), with
// the views' angles on it; empty without a map.
std::string PointingMapSvg(const Report& report);

}  // namespace pthead::report
