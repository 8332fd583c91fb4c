//! Shared colours: the plotted series per theme (one colour per shoe sensor), load colour
//! map, alarm colours, and the WCAG contrast arithmetic that checks them.
use egui::Color32;

pub const OK: Color32 = Color32::from_rgb(60, 170, 90);
pub const WARN: Color32 = Color32::from_rgb(230, 160, 40);
pub const ALARM: Color32 = Color32::from_rgb(220, 50, 50);
pub const UNKNOWN: Color32 = Color32::from_rgb(120, 120, 120);
/// Replay marks (header bar, device strip).
pub const REPLAY: Color32 = Color32::from_rgb(90, 150, 240);

/// Colours of the plotted series (Live, and the sensor colours wherever a sensor is drawn),
/// one set per egui theme: each line contrasts with the plot background (egui_plot fills it
/// with `Visuals::extreme_bg_color`) and with the band drawn under it by at least 3:1, the
/// WCAG 2.x threshold for graphical objects; the bands are translucent fills of the line
/// colours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesColors {
    /// Measured force per sensor, in [`gaitcast_wire::SHOE_SENSORS`] order.
    pub measured: [Color32; 4],
    /// The immediate prediction (one colour for every sensor).
    pub predicted: Color32,
    /// Opacity of the +-2 sigma band (the sensor colour, made translucent).
    pub band_alpha: f32,
    /// The forecast drawn ahead of now.
    pub forecast: Color32,
    /// Opacity of the forecast's +-2 sigma band.
    pub forecast_band_alpha: f32,
    /// Heel-strike markers.
    pub heel_strike: Color32,
    /// User-marked events.
    pub event: Color32,
    /// The "now" line.
    pub now: Color32,
}

impl SeriesColors {
    /// On egui's dark theme (plot background grey 10).
    pub const DARK: Self = Self {
        measured: [
            Color32::from_rgb(90, 160, 255),
            Color32::from_rgb(255, 170, 60),
            Color32::from_rgb(120, 220, 120),
            Color32::from_rgb(230, 110, 200),
        ],
        predicted: Color32::from_rgb(235, 235, 235),
        band_alpha: 0.30,
        forecast: Color32::from_rgb(250, 210, 60),
        forecast_band_alpha: 0.25,
        heel_strike: Color32::from_rgb(150, 150, 170),
        event: Color32::from_rgb(255, 90, 200),
        now: Color32::from_gray(128),
    };

    /// On egui's light theme (plot background white): darker, more saturated lines.
    pub const LIGHT: Self = Self {
        measured: [
            Color32::from_rgb(25, 95, 200),
            Color32::from_rgb(190, 85, 0),
            Color32::from_rgb(20, 130, 40),
            Color32::from_rgb(180, 40, 140),
        ],
        predicted: Color32::from_rgb(30, 30, 30),
        band_alpha: 0.22,
        forecast: Color32::from_rgb(130, 100, 0),
        forecast_band_alpha: 0.20,
        heel_strike: Color32::from_rgb(110, 110, 130),
        event: Color32::from_rgb(200, 30, 140),
        now: Color32::from_gray(110),
    };

    /// The set for `visuals` (by its `dark_mode`).
    pub fn for_visuals(visuals: &egui::Visuals) -> &'static Self {
        if visuals.dark_mode {
            &Self::DARK
        } else {
            &Self::LIGHT
        }
    }

    /// The +-2 sigma band fill of sensor `sensor` (premultiplied, translucent).
    pub fn band(&self, sensor: usize) -> Color32 {
        self.measured[sensor].gamma_multiply(self.band_alpha)
    }

    /// The forecast's band fill (premultiplied, translucent).
    pub fn forecast_band(&self) -> Color32 {
        self.forecast.gamma_multiply(self.forecast_band_alpha)
    }
}

/// Relative luminance of an opaque sRGB colour (WCAG 2.x definition), 0 (black) ..= 1 (white).
pub fn relative_luminance(color: Color32) -> f64 {
    let channel = |c: u8| {
        let c = f64::from(c) / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    0.2126 * channel(color.r()) + 0.7152 * channel(color.g()) + 0.0722 * channel(color.b())
}

/// WCAG 2.x contrast ratio of two opaque colours, 1 ..= 21 (order does not matter).
pub fn contrast_ratio(a: Color32, b: Color32) -> f64 {
    let (la, lb) = (relative_luminance(a), relative_luminance(b));
    (la.max(lb) + 0.05) / (la.min(lb) + 0.05)
}

/// The opaque colour seen when the premultiplied `fill` is painted over the opaque
/// `background` (blending in gamma space, as egui's painters do).
pub fn composite(fill: Color32, background: Color32) -> Color32 {
    let keep = 1.0 - f32::from(fill.a()) / 255.0;
    let mix = |f: u8, b: u8| (f32::from(f) + keep * f32::from(b)).round().min(255.0) as u8;
    Color32::from_rgb(
        mix(fill.r(), background.r()),
        mix(fill.g(), background.g()),
        mix(fill.b(), background.b()),
    )
}

/// Colour of sensor `sensor` on the theme of `visuals`.
pub fn sensor(visuals: &egui::Visuals, sensor: usize) -> Color32 {
    SeriesColors::for_visuals(visuals).measured[sensor]
}

/// Human names of the sensors, same order.
pub const SENSOR_NAMES: [&str; 4] = ["heel", "toe", "inner met.", "outer met."];

/// Load colour from blue (0) through yellow to red (1); `fraction` is clamped.
pub fn load_color(fraction: f64) -> Color32 {
    let f = fraction.clamp(0.0, 1.0) as f32;
    let lerp = |a: f32, b: f32, t: f32| (a + (b - a) * t).round() as u8;
    if f < 0.5 {
        let t = f * 2.0;
        Color32::from_rgb(
            lerp(40.0, 240.0, t),
            lerp(90.0, 220.0, t),
            lerp(220.0, 40.0, t),
        )
    } else {
        let t = (f - 0.5) * 2.0;
        Color32::from_rgb(lerp(240.0, 220.0, t), lerp(220.0, 40.0, t), 40)
    }
}

/// Colour of a phase in [0, 1) on a hue wheel (for limit-cycle points, phase markers and the
/// phase dial), for the dark theme (`dark_mode`) or the light one: light and a little pale on
/// dark, deep on light, so every hue keeps at least 3:1 against the plot background
/// (`extreme_bg_color`) of its theme.
pub fn phase_color(phase: f64, dark_mode: bool) -> Color32 {
    let h = phase.rem_euclid(1.0) as f32;
    if dark_mode {
        egui::ecolor::Hsva::new(h, 0.65, 0.95, 1.0).into()
    } else {
        // value in gamma space: half brightness as seen
        egui::ecolor::HsvaGamma {
            h,
            s: 0.9,
            v: 0.5,
            a: 1.0,
        }
        .into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phase_colours_stand_out_on_the_plot_background_of_either_theme() {
        for visuals in [egui::Visuals::dark(), egui::Visuals::light()] {
            for k in 0..100 {
                let phase = k as f64 / 100.0;
                let colour = phase_color(phase, visuals.dark_mode);
                for (what, background) in [
                    ("plot", visuals.extreme_bg_color),
                    ("panel", visuals.panel_fill),
                ] {
                    let ratio = contrast_ratio(colour, background);
                    assert!(
                        ratio >= 3.0,
                        "dark_mode {}: phase {phase} {colour:?} on the {what} {background:?} is {ratio:.2}:1 < 3:1",
                        visuals.dark_mode
                    );
                }
            }
        }
    }

    #[test]
    fn contrast_follows_wcag() {
        assert!((contrast_ratio(Color32::BLACK, Color32::WHITE) - 21.0).abs() < 1e-9);
        assert!((contrast_ratio(Color32::WHITE, Color32::WHITE) - 1.0).abs() < 1e-9);
        // #767676 on white is the classic 4.54:1.
        let grey = Color32::from_gray(0x76);
        assert!((contrast_ratio(grey, Color32::WHITE) - 4.54).abs() < 0.01);
        assert_eq!(
            contrast_ratio(grey, Color32::WHITE),
            contrast_ratio(Color32::WHITE, grey)
        );
    }

    #[test]
    fn composite_blends_a_premultiplied_fill() {
        let half_black = Color32::BLACK.gamma_multiply(0.5);
        let seen = composite(half_black, Color32::WHITE);
        assert!((126..=129).contains(&seen.r()), "{seen:?}");
        assert_eq!(composite(Color32::RED, Color32::WHITE), Color32::RED);
        assert_eq!(
            composite(Color32::TRANSPARENT, Color32::WHITE),
            Color32::WHITE
        );
    }
}
