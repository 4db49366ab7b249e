// Student's t distribution for small-sample intervals of the model lab (e.g. the Kt calibration's
// fit over a handful of poses, where n - 1 degrees of freedom make 1.96 sigma far too optimistic).
// Not RT.
//   CDF  F(t; nu) = 1 - I_x(nu/2, 1/2) / 2 for t >= 0, x = nu / (nu + t^2), F(-t) = 1 - F(t),
//   I_x the regularised incomplete beta function (continued fraction, modified Lentz; Press et
//   al., Numerical Recipes, 3rd ed., sec. 6.4). The quantile is found by bisection on the CDF.
#pragma once

namespace ff::lab {

// Regularised incomplete beta I_x(a, b), a, b > 0, 0 <= x <= 1.
double incomplete_beta(double a, double b, double x) noexcept;
// P(T <= t) for nu > 0 degrees of freedom.
double student_t_cdf(double t, double nu) noexcept;
// t with P(T <= t) = p, 0 < p < 1 (NaN otherwise).
double student_t_quantile(double p, double nu) noexcept;

}  // namespace ff::lab
