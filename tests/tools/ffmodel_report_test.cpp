// ffmodel report: the HTML is self-contained (inline SVG, no script, no network) and holds the
// expected plot ids; rendered with headless Chromium (skipped with a message when absent), the
// screenshot is not blank (pixel variance).
#include "lab_sim.hpp"
#include "run_process.hpp"

#include <gtest/gtest.h>
#include <png.h>

#include <cmath>
#include <filesystem>

namespace {

using ff::testing::run_process;
namespace fs = std::filesystem;

const std::string kExe = FFMODEL_EXE;
const std::string kIndustrial = std::string(FF_SOURCE_DIR) + "/config/robots/industrial-6kg-1400mm.yaml";

fs::path work_dir() {
  const fs::path d = fs::temp_directory_path() / ("ffreport_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

std::string make_log(const fs::path& dir) {
  auto truth = ff::testing::build(ff::testing::industrial_description());
  const auto config = truth;
  ff::model::Effect e;
  std::string err;
  ff::model::Effect::from_spec({"stribeck", {{"delta_fs_Nm", 15.0}, {"vs_rad_s", 0.15}, {"exponent", 1.3}}}, &e, &err);
  auto f = truth.friction(0);
  f.add_effect(e, &err);
  truth.set_friction(0, f);
  ff::testing::SimOptions o;
  o.duration_s = 6.0;
  o.current_noise_A = {0.03, 0.04, 0.03, 0.015, 0.015, 0.01};
  ff::model::ConstantVelocitySteps cv(-0.15, 0.15, {0.6, 0.3, 0.15}, 4.0);
  const auto ref = [cv](double t, ff::model::VecJ& q, ff::model::VecJ& dq, ff::model::VecJ& ddq) {
    q = ff::model::VecJ::Zero(6);
    q << 0.0, 0.4, -0.5, 0.0, 0.6, 0.0;
    dq = ff::model::VecJ::Zero(6);
    ddq = ff::model::VecJ::Zero(6);
    const auto s = cv.sample(std::fmod(t, cv.duration_s()));
    q[0] += s.q;
    dq[0] = s.dq;
    ddq[0] = s.ddq;
  };
  const std::string p = (dir / "log.csv").string();
  ff::testing::write_log(ff::testing::simulate(truth, config, ref, o), p);
  return p;
}

// Standard deviation of the luminance of a PNG (libpng simplified API); -1 on error.
double png_luminance_std(const std::string& path) {
  png_image img{};
  img.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_file(&img, path.c_str())) return -1.0;
  img.format = PNG_FORMAT_GRAY;
  std::vector<png_byte> buf(PNG_IMAGE_SIZE(img));
  if (!png_image_finish_read(&img, nullptr, buf.data(), 0, nullptr)) return -1.0;
  double s = 0.0, s2 = 0.0;
  for (png_byte b : buf) {
    s += b;
    s2 += static_cast<double>(b) * b;
  }
  const double n = static_cast<double>(buf.size());
  return std::sqrt(std::max(0.0, s2 / n - (s / n) * (s / n)));
}

TEST(FfmodelReport, self_contained_html_with_plots_renders_non_blank) {
  const fs::path dir = work_dir();
  const std::string log = make_log(dir);
  const fs::path hist = dir / "history";
  const fs::path added = dir / "added.yaml";
  auto r = run_process(kExe + " add --config " + kIndustrial + " --log " + log + " --effect stribeck --joint 1 --out " +
                       added.string() + " --history " + hist.string());
  ASSERT_EQ(r.rc, 0) << r.err;
  const fs::path html = dir / "report.html";
  r = run_process(kExe + " report --config " + kIndustrial + " --log " + log + " --out " + html.string() + " --history " +
                  hist.string() + " --joints 1,4");
  ASSERT_EQ(r.rc, 0) << r.err;
  const std::string text = ff::testing::read_text_file(html);
  for (const char* id : {"id=\"plot-time-j1\"", "id=\"plot-velocity-j1\"", "id=\"plot-position-j1\"", "id=\"plot-time-j4\"",
                         "id=\"history\"", "id=\"candidates-j1\"", "id=\"summary\""})
    EXPECT_NE(text.find(id), std::string::npos) << id;
  EXPECT_EQ(text.find("<script"), std::string::npos);
  EXPECT_EQ(text.find("src=\"http"), std::string::npos);
  EXPECT_EQ(text.find("href=\"http"), std::string::npos);
  EXPECT_NE(text.find("stribeck"), std::string::npos);

  if (std::system("command -v chromium >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "chromium not installed (scripts/install-deps test installs it): HTML checked, rendering skipped";
  const fs::path png = dir / "out.png";
  const fs::path profile = dir / "chromium-profile";
  r = run_process("timeout 120 chromium --headless --no-sandbox --disable-gpu --disable-background-networking "
                  "--disable-component-update --disable-sync --no-first-run --user-data-dir=" + profile.string() +
                  " --screenshot=" + png.string() + " --window-size=1200,2000 file://" + html.string());
  ASSERT_TRUE(fs::exists(png)) << "chromium rc " << r.rc << ": " << r.err;
  const double sd = png_luminance_std(png.string());
  std::printf("screenshot %s: luminance std %.1f (0-255)\n", png.string().c_str(), sd);
  EXPECT_GT(sd, 10.0) << "screenshot looks blank";
  fs::remove_all(dir);
}

}  // namespace
