// An analytic beating left ventricle: the ground truth of the simulated acquisition and of every
// acquisition and reconstruction test. A pure function of (point in mm, cardiac phase fraction).
//
// Coordinates are the probe's (docs/formats.md): y is depth along the probe axis (the fan apex at
// y = 0, deeper is larger y), x and z lateral, azimuth ψ = atan2(z, x), r = hypot(x, z).
//
// Model, for the phase state S(f) of phase fraction f (f = 0 is the R wave = end-diastole):
// - contraction c(f) = (1 − cos 2πg(f))/2 with the time warp g(f) = f + skew·(1 − cos 2πf)/(2π):
//   C∞ and periodic (g' = 1 + skew·sin 2πf > 0); c reaches 1 at end-systole, where g = 1/2,
//   so systole is shorter than diastole.
// - every shape parameter p(f) = p_ED + (p_ES − p_ED)·c(f): endocardial short semi-axis a, long
//   semi-axis b, wall thickness t; outer (epicardial) semi-axes a + t, b + t about the same centre.
//   The epicardial apex stays at depth apex_depth_mm, so the centre is y_c = apex_depth + b + t and
//   the base descends towards the apex in systole. The shell is cut open at the base plane
//   y_base = y_c + base_fraction·b (beyond it the ventricle is open: 'outside' tissue).
// - each cross-section is elliptical and twisted: a surface of semi-axes (A, B) has, at depth y and
//   azimuth ψ, the radius  A·k(ψ − τ(y))·sqrt(1 − ((y − y_c)/B)²)  with k(ψ) = 1 + e·cos 2ψ and the
//   twist τ(y) linear in y from τ_apex·c at the epicardial apex to τ_base·c at the base plane.
// - one valve-like leaflet: a flat disc of diameter L = 1.8·R_open and thickness h, hinged along
//   the z direction at x = −0.9·R_open on the base plane (R_open = a·sqrt(1 − base_fraction²), the
//   nominal opening radius); it swings into the cavity (towards the apex) by the angle α(f) =
//   open_deg·(E(f) + A(f)), two periodic Gaussian bumps (early filling and atrial kick), so it is
//   closed (α ≈ 0, lying in the base plane) through systole.
// Tissue precedence: leaflet, then myocardium (outside the endocardium, inside the epicardium, at
// or above the base plane), then blood (inside the endocardium, at or above the base plane), else
// outside. Echogenicity (noise free, in [0, 1]): blood weak, myocardium bright with a texture
// 1 + texture·cos 4(ψ − τ(y)) that turns with the twist, leaflet brightest, surrounding tissue
// medium, and a bright pericardial band just outside the epicardium.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>

namespace echo4d::acquisition {

enum class Tissue { blood, myocardium, leaflet, outside };
std::string to_string(Tissue tissue);

// Every parameter of the phantom, with the defaults of the bundled study (sizes in mm, angles in
// degrees). ED = end-diastole (phase 0), ES = end-systole (contraction 1).
struct PhantomParameters {
  double apex_depth_mm = 18.0;       // depth of the epicardial apex below the fan apex (fixed)
  double cavity_short_ed_mm = 22.0;  // endocardial short semi-axis a
  double cavity_short_es_mm = 15.0;
  double cavity_long_ed_mm = 38.0;  // endocardial long semi-axis b
  double cavity_long_es_mm = 31.0;
  double wall_ed_mm = 9.0;  // wall thickness t (the wall thickens as it contracts)
  double wall_es_mm = 13.0;
  double base_fraction = 0.6;      // base plane at y_c + base_fraction·b, in (0, 1)
  double ellipticity = 0.06;       // e in k(ψ) = 1 + e·cos 2ψ
  double twist_apex_es_deg = 9.0;  // rotation about +y at ES: apex and base turn opposite ways
  double twist_base_es_deg = -4.0;
  double systolic_skew = 0.7;  // time warp of the cycle, in [0, 1): end-systole at f ≈ 0.33

  double leaflet_thickness_mm = 2.0;
  double leaflet_open_deg = 70.0;
  double early_filling_phase = 0.55, early_filling_width = 0.06;  // E bump centre, σ
  double atrial_kick_phase = 0.86, atrial_kick_width = 0.035;     // A bump centre, σ
  double atrial_kick_amplitude = 0.55;

  double blood_echo = 0.05;
  double myocardium_echo = 0.4;
  double myocardium_texture = 0.25;
  double leaflet_echo = 0.85;
  double tissue_echo = 0.18;      // surrounding tissue
  double pericardium_echo = 0.8;  // bright band just outside the epicardium
  double pericardium_mm = 2.5;    // its thickness (at the equator)

  // Throws InputError naming the parameter if any is out of its range.
  void validate() const;
};

// The phantom's shape at one phase: the parameters the model above derives from f.
struct PhaseState {
  double phase = 0.0;                                  // f reduced into [0, 1)
  double contraction = 0.0;                            // c(f) in [0, 1]
  double cavity_short_mm = 0.0, cavity_long_mm = 0.0;  // a, b
  double wall_mm = 0.0;                                // t
  double outer_short_mm = 0.0, outer_long_mm = 0.0;    // a + t, b + t
  double center_y_mm = 0.0;                            // y_c
  double base_y_mm = 0.0;                              // y_base
  double apex_y_mm = 0.0;                              // epicardial apex depth
  double twist_apex_rad = 0.0, twist_base_rad = 0.0;   // τ at the apex and at the base plane
  double leaflet_angle_rad = 0.0;                      // α, 0 = closed
  double leaflet_hinge_x_mm = 0.0;                     // hinge line x (at y = y_base, along z)
  double leaflet_length_mm = 0.0;                      // L, the disc's diameter

  // τ(y): the twist of the cross-section at depth y (linear in y).
  double twist_rad(double y_mm) const;
};

class Phantom {
 public:
  explicit Phantom(PhantomParameters parameters = {});

  const PhantomParameters& parameters() const { return parameters_; }

  // The shape at phase fraction `phase` (any real number; the cycle has period 1).
  PhaseState state(double phase) const;

  Tissue tissue_at(const Eigen::Vector3d& point_mm, double phase) const;
  // Noise-free echogenicity in [0, 1] (what the speckle multiplies).
  double echo_mean(const Eigen::Vector3d& point_mm, double phase) const;
  // Inside the endocardium and not beyond the base plane (blood or a leaflet inside the cavity).
  bool inside_cavity(const Eigen::Vector3d& point_mm, double phase) const;

  // Radial distance from the probe axis to the endocardium / epicardium at depth y and azimuth ψ
  // (radians); nullopt where that surface does not cross depth y (beyond its tip or the base).
  std::optional<double> inner_radius_mm(double y_mm, double azimuth_rad, double phase) const;
  std::optional<double> outer_radius_mm(double y_mm, double azimuth_rad, double phase) const;

  // Closed-form volumes (ml) of the cavity and of the myocardial shell, both cut at the base
  // plane: a cross-section at depth y has area π·A²·(1 − u²/B²)·(1 + e²/2), u = y − y_c, whatever
  // the twist; integrated from the tip to the base plane.
  double cavity_volume_ml(double phase) const;
  double myocardium_volume_ml(double phase) const;

  // The state of phase (precomputed per frame) versions of the point queries.
  Tissue tissue_at(const Eigen::Vector3d& point_mm, const PhaseState& state) const;
  double echo_mean(const Eigen::Vector3d& point_mm, const PhaseState& state) const;

 private:
  bool in_leaflet(const Eigen::Vector3d& p, const PhaseState& s) const;
  PhantomParameters parameters_;
};

}  // namespace echo4d::acquisition
