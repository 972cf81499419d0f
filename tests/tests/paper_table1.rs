//! The paper's Table 1 request times replayed on the example city through the firmware
//! supervisor: every served request has T_check = T_request + T_max, and the airspace is
//! released exactly at the multiples of N_T = 50 and at each T_check.

use std::collections::BTreeSet;
use std::path::Path;

use host_tools::city::City;
use host_tools::generate::build;
use host_tools::generate::laplace::SolveOptions;
use skyroad_firmware::supervisor::{Config, Event, Request, RequestReply, Step, Supervisor};
use skyroad_shared::graph::encode::encode;
use skyroad_shared::GraphView;

/// Steps.
const T_REQUEST: [u32; 20] = [
    8, 26, 31, 52, 82, 97, 145, 165, 182, 200, 208, 213, 238, 263, 311, 326, 355, 445, 461, 484,
];

#[test]
fn table_1_request_times_on_the_example_city() {
    let city = City::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json"))
        .unwrap();
    let built = build(&city, [0; 32], &SolveOptions::default()).unwrap();
    let bytes = encode(&built.data).unwrap();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let n = g.segment_count();
    let mut sup = Box::new(Supervisor::<8192, 32, 512, 32>::new(Config::DEFAULT));
    sup.attach(&g).unwrap();

    // Seeded start/goal pairs (a small LCG: the test needs no RNG crate).
    let mut seed = 0x2545_f491u32;
    let mut next = || {
        seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        seed % n
    };
    let mut served: Vec<(u32, Step, Step, Step)> = Vec::new();
    let mut release_steps = BTreeSet::new();
    let mut expected = BTreeSet::new();
    for k in (0..=600).map(Step) {
        // Progress at time k: one segment per step since allocation.
        for &(uas, _, t_alloc, _) in &served {
            let Some(f) = sup.flight(uas) else { continue };
            if f.done() {
                continue;
            }
            let len = f.path_len();
            let done = (k.since(t_alloc) as u16).min(len);
            if done == len {
                sup.arrived(uas).unwrap();
            } else {
                sup.progress(uas, done).unwrap();
            }
        }
        // Step 0 ran when the graph was attached (Algorithm 1's initial conditions, nothing
        // to release); ticking it again does nothing.
        if k > Step::ZERO && (k.get() % 50 == 0 || sup.flights().any(|f| f.t_check == k)) {
            expected.insert(k);
        }
        let mut events = heapless::Vec::<Event, 64>::new();
        let report = sup.step(&g, k, &mut events).unwrap();
        assert_eq!(report.lost_events, 0);
        if report.released {
            release_steps.insert(k);
        }
        if let Some(i) = T_REQUEST.iter().position(|&t| Step(t) == k) {
            let uas = i as u32 + 1;
            let reply = loop {
                let (start, goal) = (next(), next());
                if start == goal {
                    continue;
                }
                match sup
                    .submit(
                        &g,
                        Request {
                            uas,
                            start,
                            goal,
                            submitted: k,
                            speed_cm_s: 0,
                            airframe: skyroad_firmware::Airframe::MULTIROTOR,
                        },
                    )
                    .unwrap()
                {
                    RequestReply::Allocated {
                        t_max,
                        t_check,
                        len,
                    } => {
                        assert_eq!(t_max, u32::from(len), "one step per segment (alpha = 1)");
                        break (t_max, t_check);
                    }
                    // A pair with no path now: the paper draws again.
                    RequestReply::Rejected(_) => continue,
                    RequestReply::Queued => {
                        sup.cancel(uas).unwrap();
                        continue;
                    }
                }
            };
            assert_eq!(
                reply.1,
                k.saturating_add(reply.0),
                "Eq. 3: T_check = T_request + T_max"
            );
            served.push((uas, k, k, reply.1));
        }
    }
    assert_eq!(served.len(), 20);
    assert_eq!(
        release_steps, expected,
        "releases exactly at multiples of 50 and each T_check"
    );
    for &(_, _, _, t_check) in &served {
        assert!(release_steps.contains(&t_check));
    }
    for m in (50..=600).step_by(50) {
        assert!(release_steps.contains(&Step(m)));
    }
    assert_eq!(
        sup.flights().count(),
        0,
        "everyone arrived and was released"
    );
    println!("UAS  T_request  T_max  T_check");
    for (uas, t_req, _, t_check) in &served {
        println!(
            "{uas:3}  {t_req:9}  {:5}  {t_check:7}",
            t_check.since(*t_req)
        );
    }
}
