//! Convergence order of the samplers: on a scene with a hard silhouette edge and a soft
//! shadow, the RMSE against a high-sample reference must fall faster with stratified
//! (jittered) samples than with independent random ones.

mod common;
use common::{log_log_slope, render_src, rmse, EDGE_SCENE};

/// RMSE against the reference at each count, pooled over a few seeds to tame the noise of
/// the error itself.
fn errors(sampler: &str, counts: &[u32], reference: &[penumbra::color::Rgb]) -> Vec<f64> {
    let src = EDGE_SCENE.replace("\"jittered\"", &format!("\"{sampler}\""));
    counts
        .iter()
        .map(|&n| {
            let mse: f64 = (1..=4)
                .map(|seed| rmse(&render_src(&src, n, seed), reference).powi(2))
                .sum::<f64>()
                / 4.0;
            mse.sqrt()
        })
        .collect()
}

#[test]
fn stratified_samplers_converge_faster_than_random() {
    // Reference: 4096 jittered samples (64 x 64 strata), a seed no estimate uses.
    let reference = render_src(EDGE_SCENE, 4096, 1000);
    let counts = [4u32, 16, 64, 256];
    let xs: Vec<f64> = counts.iter().map(|&n| n as f64).collect();
    let slope = |sampler: &str| log_log_slope(&xs, &errors(sampler, &counts, &reference));
    let random = slope("random");
    let jittered = slope("jittered");
    let poisson = slope("poisson");
    let sobol = slope("sobol");
    eprintln!("slopes: random {random:.3}, jittered {jittered:.3}, poisson {poisson:.3}, sobol {sobol:.3}");
    // Independent samples converge as N^-1/2 (measured: -0.505); stratifying edges and
    // penumbrae gives up to N^-3/4 in the limit (measured, each half of the passes
    // stratified on its own: jittered -0.63, Sobol -0.71). Poisson-disk points are evenly
    // spread but not stratified (measured -0.64).
    assert!((-0.6..=-0.4).contains(&random), "random slope {random}");
    assert!(
        jittered < random - 0.1,
        "jittered slope {jittered} vs random {random}"
    );
    assert!(jittered < -0.6, "jittered slope {jittered}");
    assert!(
        sobol < random - 0.1,
        "sobol slope {sobol} vs random {random}"
    );
    assert!(
        poisson < random - 0.05,
        "poisson slope {poisson} vs random {random}"
    );
}
