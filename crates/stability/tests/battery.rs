//! The stability battery as integration tests: every case within its stated bound,
//! and the comparisons the battery exists to show (overshooting against plain
//! shooting, the ambient term, the energy at the depth cap) hold, over every backend.

use espelho_raycast::{each_backend, Backend};
use espelho_stability::{markdown, CaseReport};

fn assert_all_hold(backend: Backend, reports: &[CaseReport]) {
    let broken: Vec<&CaseReport> = reports.iter().filter(|r| !r.passed()).collect();
    assert!(
        broken.is_empty(),
        "{}: cases outside their bounds:\n{}",
        backend.name(),
        markdown(&broken.into_iter().cloned().collect::<Vec<_>>())
    );
}

fn find<'a>(reports: &'a [CaseReport], case: &str) -> &'a CaseReport {
    reports.iter().find(|r| r.case == case).unwrap_or_else(|| panic!("no case `{case}`"))
}

#[test]
fn stiff_furnaces_converge_to_the_exact_answer_and_acceleration_pays() {
    each_backend(|backend| {
        let reports = espelho_stability::stiff(backend).unwrap();
        assert_all_hold(backend, &reports);
        for rho in ["0.9", "0.99", "0.999"] {
            let plain = find(&reports, &format!("furnace ρ = {rho}, plain"));
            let fast = find(&reports, &format!("furnace ρ = {rho}, overshooting"));
            assert_eq!(fast.stop, "Residual", "ρ = {rho}: overshooting must reach the residual");
            assert!(fast.residual <= 1e-3);
            // Plain shooting at ρ = 0.999 stops at the shot budget far from the residual
            // (the exact form factors lose no light, so there is more to shoot): there the
            // budget is only a lower bound on what it needs.
            let factor = if plain.stop == "ShotBudget" { 4 } else { 5 };
            assert!(
                fast.shots * factor <= plain.shots,
                "ρ = {rho}: {} shots overshooting, {} plain ({})",
                fast.shots,
                plain.shots,
                plain.stop
            );
            let ambient = find(&reports, &format!("furnace ρ = {rho}, two sweeps + ambient"));
            assert!(
                ambient.error.mean * 10.0 < ambient.extra["error_without_ambient_mean"],
                "ρ = {rho}: the ambient term must shrink the unconverged error tenfold"
            );
        }
        let plain = find(&reports, "non-uniform closed box, plain");
        let fast = find(&reports, "non-uniform closed box, overshooting");
        assert!(fast.shots < plain.shots, "overshooting {} shots, plain {}", fast.shots, plain.shots);
    });
}

#[test]
fn scaled_scenes_give_the_same_radiance() {
    each_backend(|backend| {
        assert_all_hold(backend, &espelho_stability::scale(backend).unwrap());
    });
}

#[test]
fn contact_edge_on_and_grazing_stay_finite_and_near_exact() {
    each_backend(|backend| {
        assert_all_hold(backend, &espelho_stability::contact(backend).unwrap());
    });
}

#[test]
fn facing_mirrors_converge_with_depth_and_report_the_cap() {
    each_backend(|backend| {
        let reports = espelho_stability::chains(backend).unwrap();
        assert_all_hold(backend, &reports);
        for mode in ["images", "flux"] {
            let lost: Vec<f64> = [1, 2, 4, 8, 16, 32, 64]
                .iter()
                .map(|d| find(&reports, &format!("facing mirrors, depth {d}, {mode}")).extra["lost_at_cap_fraction"])
                .collect();
            assert!(lost[0] > 0.05, "{mode}: depth 1 must lose a visible share at the cap: {lost:?}");
            assert!(lost.windows(2).all(|w| w[1] <= w[0]), "{mode}: energy at the cap must fall with depth: {lost:?}");
            assert_eq!(lost[6], 0.0, "{mode}: nothing reaches depth 64 here");
        }
    });
}

#[test]
fn emitters_across_nine_decades_are_all_accounted() {
    each_backend(|backend| {
        assert_all_hold(backend, &espelho_stability::dynamic_range(backend).unwrap());
    });
}

#[test]
fn f32_accumulation_stays_close_to_f64_on_stiff_furnaces() {
    each_backend(|backend| {
        assert_all_hold(backend, &espelho_stability::precision(backend).unwrap());
    });
}
