// The model lab core in one include: log format v1 I/O (log/, ff_log), differentiation, fit statistics,
// least squares. Model-independent (no dependency on model/); see each header for formulas.
#pragma once

#include "tools/ffmodel/lab/differentiate.hpp"
#include "tools/ffmodel/lab/least_squares.hpp"
#include "log/log_v1.hpp"
#include "tools/ffmodel/lab/stats.hpp"
