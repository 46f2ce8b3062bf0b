//! Run statistics for outside tools (the thesis simulator's "Statistics" pane, Ch. 5.1.1 d),
//! published as JSON on `telemetry/metrics` and written as CSV rows.

use serde::{Deserialize, Serialize};

/// Column names of [`MetricsSample::csv_row`], in order, without a newline. Columns added
/// later are appended at the end, so the older ones keep their positions.
pub const METRICS_CSV_HEADER: &str = "t,tick,robots,coverage_m2,mean_speed,mean_density,mean_separation,separation_std,mean_neighbors,components,collisions,delivered,dropped,late_frames,mean_neighbor_distance,neighbor_distance_std,nearest_spacing,nearest_spacing_std";

/// One sample of the swarm's statistics. Means over an empty set are 0 (JSON has no NaN).
/// Counters (`collisions`, `delivered`, `dropped`, `late_frames`) are totals since the
/// start of the run.
///
/// "Within R_c" means an edge of the radio graph: d_ij ≤ min(R_c,i, R_c,j). Separation
/// comes three ways: over all such pairs (`mean_separation`, which mixes the first and
/// second lattice rings), per robot (`mean_neighbor_distance`) and to the nearest
/// neighbour (`nearest_spacing`); the per-robot ones skip robots without neighbours.
/// Fields added after the first release default to 0 when missing from older JSON.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MetricsSample {
    /// Simulated time [s].
    pub t: f64,
    /// World tick.
    pub tick: u64,
    /// Live robots.
    pub robots: u32,
    /// Area of the union of the robots' R_s discs within free space [m²].
    pub coverage_m2: f64,
    /// Mean robot speed [m/s].
    pub mean_speed: f64,
    /// Mean of the broadcast densities ρ_i.
    pub mean_density: f64,
    /// Mean distance over all pairs of robots within R_c of each other [m].
    pub mean_separation: f64,
    /// Population standard deviation of those pair distances [m].
    pub separation_std: f64,
    /// Mean number of robots within R_c of a robot.
    pub mean_neighbors: f64,
    /// Connected components of the radio graph.
    pub components: u32,
    /// Moves blocked by an obstacle or the bounds.
    pub collisions: u64,
    /// Broadcasts delivered to a receiver.
    pub delivered: u64,
    /// Broadcasts to a receiver in range that the radio lost.
    pub dropped: u64,
    /// Robot outputs that arrived too late for their tick.
    pub late_frames: u64,
    /// Mean over robots with ≥ 1 neighbour within R_c of r̄_i, the robot's mean distance to
    /// those neighbours [m].
    #[serde(default)]
    pub mean_neighbor_distance: f64,
    /// Population standard deviation of r̄_i across those robots [m].
    #[serde(default)]
    pub neighbor_distance_std: f64,
    /// Mean over robots with ≥ 1 neighbour within R_c of the distance to the nearest one [m].
    #[serde(default)]
    pub nearest_spacing: f64,
    /// Population standard deviation of those nearest distances across robots [m].
    #[serde(default)]
    pub nearest_spacing_std: f64,
}

impl MetricsSample {
    /// The sample as one CSV line matching [`METRICS_CSV_HEADER`], without a newline.
    /// Floats are written in Rust's shortest round-trip form.
    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.t,
            self.tick,
            self.robots,
            self.coverage_m2,
            self.mean_speed,
            self.mean_density,
            self.mean_separation,
            self.separation_std,
            self.mean_neighbors,
            self.components,
            self.collisions,
            self.delivered,
            self.dropped,
            self.late_frames,
            self.mean_neighbor_distance,
            self.neighbor_distance_std,
            self.nearest_spacing,
            self.nearest_spacing_std
        )
    }

    /// The sample as JSON, as published on `telemetry/metrics`.
    pub fn to_json(&self) -> String {
        // A struct of numbers always serialises; non-finite floats become `null`.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Parse a JSON sample.
    pub fn from_json(s: &str) -> Result<MetricsSample, serde_json::Error> {
        serde_json::from_str(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_row_matches_header() {
        let m = MetricsSample {
            t: 1.5,
            tick: 30,
            robots: 4,
            coverage_m2: 2.25,
            components: 1,
            late_frames: 3,
            mean_neighbor_distance: 1.25,
            nearest_spacing: 0.5,
            nearest_spacing_std: 0.125,
            ..Default::default()
        };
        let row = m.csv_row();
        assert_eq!(
            row.split(',').count(),
            METRICS_CSV_HEADER.split(',').count()
        );
        assert_eq!(row, "1.5,30,4,2.25,0,0,0,0,0,1,0,0,0,3,1.25,0,0.5,0.125");
        let back = MetricsSample::from_json(&m.to_json()).expect("json");
        assert_eq!(back, m);
    }

    #[test]
    fn header_keeps_the_original_columns_in_place() {
        let cols: Vec<&str> = METRICS_CSV_HEADER.split(',').collect();
        assert_eq!(
            cols[..14],
            [
                "t",
                "tick",
                "robots",
                "coverage_m2",
                "mean_speed",
                "mean_density",
                "mean_separation",
                "separation_std",
                "mean_neighbors",
                "components",
                "collisions",
                "delivered",
                "dropped",
                "late_frames"
            ]
        );
        assert_eq!(
            cols[14..],
            [
                "mean_neighbor_distance",
                "neighbor_distance_std",
                "nearest_spacing",
                "nearest_spacing_std"
            ]
        );
    }

    #[test]
    fn json_round_trip_carries_the_new_separation_fields() {
        let m = MetricsSample {
            mean_separation: 1.3,
            separation_std: 0.29,
            mean_neighbor_distance: 1.1,
            neighbor_distance_std: 0.05,
            nearest_spacing: 0.98,
            nearest_spacing_std: 0.02,
            ..Default::default()
        };
        let json = m.to_json();
        for name in [
            "\"mean_neighbor_distance\":1.1",
            "\"neighbor_distance_std\":0.05",
            "\"nearest_spacing\":0.98",
            "\"nearest_spacing_std\":0.02",
        ] {
            assert!(json.contains(name), "{name} missing from {json}");
        }
        assert_eq!(MetricsSample::from_json(&json).expect("json"), m);
    }

    #[test]
    fn older_json_without_the_new_fields_still_parses() {
        let old = r#"{"t":1.5,"tick":30,"robots":4,"coverage_m2":2.25,"mean_speed":0.5,"mean_density":0.3,"mean_separation":1.2,"separation_std":0.25,"mean_neighbors":3,"components":1,"collisions":2,"delivered":10,"dropped":1,"late_frames":0}"#;
        let m = MetricsSample::from_json(old).expect("old sample");
        assert_eq!(m.tick, 30);
        assert_eq!(m.mean_separation, 1.2);
        assert_eq!(m.separation_std, 0.25);
        assert_eq!(m.mean_neighbor_distance, 0.0);
        assert_eq!(m.neighbor_distance_std, 0.0);
        assert_eq!(m.nearest_spacing, 0.0);
        assert_eq!(m.nearest_spacing_std, 0.0);
    }
}
