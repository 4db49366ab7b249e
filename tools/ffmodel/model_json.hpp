// The model as JSON (ffmodel model --json; also embedded by other commands).
#pragma once

#include "tools/ffmodel/cli.hpp"

namespace ff::ffmodel {
Json model_json(const model::Model& m);
}
