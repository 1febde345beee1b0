//! The progressive driver without a window: cancellation, restart, pause, a storm of
//! parameter changes, and the per-pass history.

mod common;
use penumbra::bvh::Bvh;
use penumbra::driver::{Frame, Job, Lane, Worker};
use penumbra::material::Spread;
use penumbra::render::RenderSession;
use penumbra::scene::Scene;
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

/// A scene whose passes take tens of milliseconds, so there is time to interrupt one.
fn slow_scene(radius: f32, samples: u32) -> Scene {
    let mut s = penumbra::scene::load(std::path::Path::new("scenes/demo.toml")).unwrap();
    s.settings.width = 320;
    s.settings.height = 240;
    s.settings.samples = samples;
    s.lights[0].radius = radius;
    s
}

fn job(generation: u64, scene: Scene, bvh: &Arc<Bvh>) -> Job {
    Job {
        generation,
        lane: Lane::A,
        scene,
        bvh: Some(Arc::clone(bvh)),
        exposure: 1.0,
        error_goal: None,
    }
}

/// Waits (up to 20 s) for a frame satisfying `done`, returning it.
fn wait_for(worker: &Worker, done: impl Fn(&Frame) -> bool) -> Frame {
    wait_in(worker, Lane::A, done)
}

/// The same for a frame of `lane`.
fn wait_in(worker: &Worker, lane: Lane, done: impl Fn(&Frame) -> bool) -> Frame {
    let start = Instant::now();
    loop {
        if let Some(f) = worker.take_frame(lane) {
            if done(&f) {
                return f;
            }
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "timed out waiting for a frame"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn bits(v: &[penumbra::color::Rgb]) -> Vec<u32> {
    v.iter()
        .flat_map(|c| c.to_array())
        .map(f32::to_bits)
        .collect()
}

#[test]
fn restart_mid_pass_leaves_no_sample_of_the_old_settings() {
    let base = slow_scene(0.8, 4);
    let bvh = Arc::new(Bvh::build(&base.primitives, base.camera.shutter));
    let worker = Worker::spawn(2, || {});
    worker.start(job(1, slow_scene(0.8, 50), &bvh));
    // Let it finish a pass, then change the light radius while the next one is running.
    wait_for(&worker, |f| f.generation == 1 && f.stats.passes >= 1);
    let start = Instant::now();
    while !worker.is_busy() {
        assert!(start.elapsed() < Duration::from_secs(5));
        std::hint::spin_loop();
    }
    worker.start(job(2, slow_scene(0.1, 4), &bvh));
    let got = wait_for(&worker, |f| f.generation == 2 && f.stats.passes == 4);
    // A clean render with the new radius and the same seed must match bit for bit.
    let mut clean = RenderSession::with_bvh(slow_scene(0.1, 4), Arc::clone(&bvh)).unwrap();
    while !clean.is_done() {
        clean.run_pass(&|| false).unwrap();
    }
    assert_eq!(bits(&got.linear), bits(&clean.film().resolve()));
}

#[test]
fn pause_stops_the_pass_count_and_resume_continues() {
    let scene = slow_scene(0.8, 10_000);
    let bvh = Arc::new(Bvh::build(&scene.primitives, scene.camera.shutter));
    let worker = Worker::spawn(2, || {});
    worker.start(job(1, scene, &bvh));
    wait_for(&worker, |f| f.stats.passes >= 2);
    worker.set_paused(true);
    std::thread::sleep(Duration::from_millis(200));
    let _ = worker.take_frame(Lane::A); // the pass that may have finished as the pause came in
    std::thread::sleep(Duration::from_millis(400));
    assert!(
        worker.take_frame(Lane::A).is_none(),
        "no pass may finish while paused"
    );
    assert!(!worker.is_busy());
    worker.set_paused(false);
    wait_for(&worker, |_| true);
}

#[test]
fn a_thousand_rapid_changes_neither_deadlock_nor_leak() {
    let scene = slow_scene(0.8, 2);
    let bvh = Arc::new(Bvh::build(&scene.primitives, scene.camera.shutter));
    let worker = Worker::spawn(2, || {});
    for generation in 1..=1000u64 {
        let mut s = scene.clone();
        s.lights[0].radius = (generation % 17) as f32 * 0.05;
        s.materials[0].spread = Spread::new((generation % 5) as f32 * 0.1);
        worker.start(job(generation, s, &bvh));
        if generation % 100 == 0 {
            worker.set_paused(generation % 200 == 0);
            worker.set_exposure(Lane::A, generation as f32 / 1000.0);
        }
    }
    worker.set_paused(false);
    let last = wait_for(&worker, |f| f.generation == 1000 && f.stats.passes == 2);
    assert_eq!(last.target, 2);
    drop(last);
    assert!(
        worker.take_frame(Lane::A).is_none(),
        "nothing newer than the last pass"
    );
    // Only the test and the finished session hold the hierarchy: no job was left behind.
    assert_eq!(Arc::strong_count(&bvh), 2);
    drop(worker);
    assert_eq!(
        Arc::strong_count(&bvh),
        1,
        "dropping the worker releases its session"
    );
}

#[test]
fn raising_the_target_continues_instead_of_restarting() {
    let scene = slow_scene(0.8, 3);
    let bvh = Arc::new(Bvh::build(&scene.primitives, scene.camera.shutter));
    let worker = Worker::spawn(2, || {});
    worker.start(job(1, scene, &bvh));
    wait_for(&worker, |f| f.stats.passes == 3);
    worker.set_target(Lane::A, 6);
    let f = wait_for(&worker, |f| f.stats.passes == 6);
    assert_eq!((f.generation, f.target), (1, 6));
}

#[test]
fn frames_carry_the_record_of_every_pass() {
    let mut scene = slow_scene(0.8, 6);
    (scene.settings.width, scene.settings.height) = (64, 48);
    let bvh = Arc::new(Bvh::build(&scene.primitives, scene.camera.shutter));
    let worker = Worker::spawn(2, || {});
    worker.start(job(1, scene, &bvh));
    let f = wait_for(&worker, |f| f.stats.passes == 6);
    let records = f.history.records();
    assert_eq!(records.len(), 6);
    for (i, r) in records.iter().enumerate() {
        assert_eq!(r.pass, i as u32);
        assert!(r.rays.camera == 64 * 48 && r.rays.total() > r.rays.camera);
        // No estimate from one pass; from two on, a positive one.
        assert_eq!(r.estimated_rmse.is_some(), i >= 1, "pass {i}");
        assert!(r.estimated_rmse.is_none_or(|e| e > 0.0));
    }
    assert!(records.windows(2).all(|w| w[1].elapsed > w[0].elapsed));
    assert_eq!(
        records[5].elapsed, f.stats.time,
        "the last record's elapsed is the total"
    );
    assert_eq!(records[5].estimated_rmse, f.estimated_rmse);
}

#[test]
fn a_restart_shows_coarse_previews_first_and_they_leave_the_film_alone() {
    // 320 x 240: a 1/8 preview (40 x 30), then 1/4 (80 x 60), then the passes themselves,
    // which match a render that never previewed, bit for bit.
    let scene = slow_scene(0.8, 3);
    let bvh = Arc::new(Bvh::build(&scene.primitives, scene.camera.shutter));
    // The worker's notification waits until the test has taken the frame it announces, so
    // no frame is replaced unseen by the next, however fast the previews render (polling
    // alone missed the 1/8 preview once it took under a millisecond).
    let (published, announced) = mpsc::sync_channel::<()>(0);
    let (taken, acknowledged) = mpsc::sync_channel::<()>(0);
    let acknowledged = Mutex::new(acknowledged);
    let worker = Worker::spawn(2, move || {
        if published.send(()).is_ok() {
            let _ = acknowledged.lock().unwrap().recv();
        }
    });
    worker.start(job(1, scene.clone(), &bvh));
    // Every frame up to the first of the render itself.
    let mut sizes = Vec::new();
    loop {
        announced
            .recv_timeout(Duration::from_secs(20))
            .expect("a frame within 20 s");
        let f = worker
            .take_frame(Lane::A)
            .expect("the frame just announced");
        taken.send(()).unwrap();
        sizes.push((f.width, f.height, f.preview));
        if !f.preview {
            break;
        }
        assert_eq!((f.full_size, f.stats.passes), ((320, 240), 0));
        assert!(f.pixel_error.is_empty() && f.estimated_rmse.is_none());
    }
    // From here frames are polled: the worker no longer waits for the test.
    drop((announced, taken));
    assert_eq!(
        sizes[0],
        (40, 30, true),
        "the first image is the 1/8 preview"
    );
    assert!(sizes.contains(&(80, 60, true)), "then 1/4: {sizes:?}");
    let done = wait_for(&worker, |f| f.stats.passes == 3);
    assert!(!done.preview && (done.width, done.height) == (320, 240));
    let mut clean = RenderSession::with_bvh(scene, Arc::clone(&bvh)).unwrap();
    while !clean.is_done() {
        clean.run_pass(&|| false).unwrap();
    }
    assert_eq!(bits(&done.linear), bits(&clean.film().resolve()));
}

#[test]
fn an_error_goal_stops_the_render_once_the_estimate_meets_it() {
    // The demo at 320 x 240 with a target of 10,000 samples and a goal of 6%: the session
    // stops as soon as its estimate is that low, long before the target, and says when.
    let mut scene = slow_scene(0.8, 10_000);
    scene.settings.width = 80;
    scene.settings.height = 60;
    let mut s = RenderSession::new(scene).unwrap();
    s.set_error_goal(Some(0.06));
    while !s.is_done() {
        s.run_pass(&|| false).unwrap();
    }
    let (passes, error) = (s.stats().passes, s.relative_error().unwrap());
    assert!(
        error <= 0.06 && passes < 10_000,
        "{passes} passes, error {error}"
    );
    assert_eq!(s.goal_reached(), Some(s.stats().time));
    // One pass fewer had not met it (the same passes, without a goal): the rule stops at
    // the first pass that does.
    let mut fewer = RenderSession::new(s.scene().clone()).unwrap();
    for _ in 1..passes {
        fewer.run_pass(&|| false).unwrap();
    }
    assert!(fewer.relative_error().unwrap() > 0.06);
    // A lower goal carries on from there.
    s.set_error_goal(Some(0.03));
    assert!(!s.is_done());
}

#[test]
fn two_lanes_interleave_at_equal_time_and_each_matches_its_own_render() {
    // A with a large light, B with a small one (B's passes cost about the same): both
    // render in turns, the one with less time so far first, so when both are done their
    // times differ by about a pass, and each image is its own clean render bit for bit.
    let (a, b) = (slow_scene(0.8, 6), slow_scene(0.1, 6));
    let bvh = Arc::new(Bvh::build(&a.primitives, a.camera.shutter));
    let worker = Worker::spawn(2, || {});
    worker.start(job(1, a.clone(), &bvh));
    worker.start(Job {
        lane: Lane::B,
        ..job(2, b.clone(), &bvh)
    });
    // Halfway, neither side is far ahead: the lane behind in time always goes first.
    let half = wait_in(&worker, Lane::A, |f| f.stats.passes >= 3);
    let b_half = wait_in(&worker, Lane::B, |f| f.stats.passes >= 2);
    assert!(
        b_half.stats.passes <= half.stats.passes + 2,
        "B {} passes while A had {}",
        b_half.stats.passes,
        half.stats.passes
    );
    let fa = wait_in(&worker, Lane::A, |f| f.stats.passes == 6);
    let fb = wait_in(&worker, Lane::B, |f| f.stats.passes == 6);
    assert_eq!(
        (fa.lane, fa.generation, fb.lane, fb.generation),
        (Lane::A, 1, Lane::B, 2)
    );
    for (frame, scene) in [(&fa, a), (&fb, b)] {
        let mut clean = RenderSession::with_bvh(scene, Arc::clone(&bvh)).unwrap();
        while !clean.is_done() {
            clean.run_pass(&|| false).unwrap();
        }
        assert_eq!(bits(&frame.linear), bits(&clean.film().resolve()));
    }
    assert_ne!(bits(&fa.linear), bits(&fb.linear), "the sides differ");
    // Stopping B leaves A alone and hands over nothing more from B.
    worker.stop(Lane::B);
    worker.set_target(Lane::A, 7);
    wait_in(&worker, Lane::A, |f| f.stats.passes == 7);
    assert!(worker.take_frame(Lane::B).is_none());
}

#[test]
fn the_lane_behind_in_render_time_renders_next() {
    // B starts after A has rendered 4 passes: B then runs alone until its time catches up,
    // so A gains at most a pass or two while B renders its first 4.
    let (a, b) = (slow_scene(0.8, 10_000), slow_scene(0.8, 10_000));
    let bvh = Arc::new(Bvh::build(&a.primitives, a.camera.shutter));
    let worker = Worker::spawn(2, || {});
    worker.start(job(1, a, &bvh));
    let before = wait_in(&worker, Lane::A, |f| f.stats.passes >= 4);
    worker.start(Job {
        lane: Lane::B,
        ..job(2, b, &bvh)
    });
    wait_in(&worker, Lane::B, |f| f.stats.passes >= 4);
    worker.set_paused(true);
    // The history is shared with the session and holds every pass, published or not.
    let after = before.history.records().len() as u32;
    assert!(
        after <= before.stats.passes + 2,
        "A went from {} to {after} passes while B caught up",
        before.stats.passes,
    );
}
