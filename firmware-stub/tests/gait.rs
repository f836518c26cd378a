#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
//! The gait sequencer: Fig. 9's general gait and Fig. 13's short- and long-wave patterns,
//! checked on the gate pins at exact ticks.

mod common;
use common::{Bench, ChannelReplay, refused, replay_schedule};
use meshworm_firmware::gait::{
    MIN_CLIPPED_PULSE_MS, PAPER_LONG_WAVE, PAPER_SHORT_WAVE, contracts, long_wave, short_wave,
    slot_pulse_ms,
};
use meshworm_firmware::heat::{HEAT_ONE_MS, heat_after, ms_until_budget};
use meshworm_firmware::thermal::{MARGIN_K, ThermalLimit, ThermalModel};
use meshworm_firmware::{Config, Millis};
use meshworm_protocol::{
    Direction, Duty, ErrorCode, Gait, GaitDone, GaitPhase, LimitKind, Pulse, Request, SafetyTrip,
    TripReason, Uplink,
};

/// The literal reading of the paper's long wave: a full 200 ms pulse in each of a segment's
/// two slots (a 400 ms contraction split over two slots), which the thermal bound clips.
const LONG_WAVE_FULL_PULSES: Gait = long_wave(5, 2500, 400, Duty::FULL, Direction::Forward, None);

/// The 8-channel board with the longest watchdog, so a test may run gaits for 5 s unattended.
fn board() -> Bench<8> {
    let mut limits = Config::ATMEGA88PA_LIMITS;
    limits.watchdog_ms = 5000;
    Bench::session(Config::ATMEGA88PA.with_limits(limits))
}

/// The next off edge of `segment` after `on`.
fn off_after(bench: &Bench<8>, segment: usize, on: u32) -> Option<u32> {
    bench
        .edges(segment)
        .iter()
        .find(|&&(t, level)| !level && t > on)
        .map(|e| e.0)
}

/// Whether the board reported `SafetyTrip{segment, reason}` at `tick`.
fn trip_at(bench: &Bench<8>, segment: usize, reason: TripReason, tick: u32) -> bool {
    bench.events().contains(&Uplink::SafetyTrip(SafetyTrip {
        channel: u8::try_from(segment).unwrap(),
        reason,
        timestamp_ms: tick,
    }))
}

/// Whether the board reported `SafetyTrip{segment, HeatBudget}` at `tick`.
fn heat_trip_at(bench: &Bench<8>, segment: usize, tick: u32) -> bool {
    trip_at(bench, segment, TripReason::HeatBudget, tick)
}

/// Whether the board reported a clip (heat budget, wire or mesh limit) of `segment` at `tick`.
fn clip_trip_at(bench: &Bench<8>, segment: usize, tick: u32) -> bool {
    [
        TripReason::HeatBudget,
        TripReason::WireTemperature,
        TripReason::MeshTemperature,
    ]
    .into_iter()
    .any(|reason| trip_at(bench, segment, reason, tick))
}

/// The trips received, as `(tick, channel, reason)`, sorted.
fn trip_list(bench: &Bench<8>) -> Vec<(u32, u8, TripReason)> {
    let mut trips: Vec<_> = bench
        .trips()
        .into_iter()
        .map(|t| (t.timestamp_ms, t.channel, t.reason))
        .collect();
    trips.sort_by_key(|&(t, c, _)| (t, c));
    trips
}

/// Slot start ticks at which `segment` is contracted during the first `cycles` cycles of a gait
/// started at `start`.
fn pulse_starts(gait: &Gait, start: u32, cycles: u32, segment: u8) -> Vec<u32> {
    let segments = u32::from(gait.segments);
    let period = u32::from(gait.period_ms);
    (0..cycles)
        .flat_map(|cycle| (0..gait.segments).map(move |slot| (cycle, slot)))
        .filter(|&(_, slot)| contracts(gait, slot, segment))
        .map(|(cycle, slot)| start + cycle * period + u32::from(slot) * period / segments)
        .collect()
}

/// Which channels switched on at each slot start, as a slot × segment 0/1 matrix, and checks
/// every one switched off exactly one slot's pulse later — or earlier, clipped by the thermal model
/// or the heat budget, with the matching trip at that tick.
fn activation_matrix(bench: &Bench<8>, gait: &Gait, start: u32, cycle: u32) -> Vec<Vec<u8>> {
    let segments = u32::from(gait.segments);
    let period = u32::from(gait.period_ms);
    (0..segments)
        .map(|slot| {
            let slot_start = start + cycle * period + slot * period / segments;
            (0..usize::from(gait.segments))
                .map(|segment| {
                    let edges = bench.edges(segment);
                    let on = edges.contains(&(slot_start, true));
                    if on {
                        let full = slot_start + slot_pulse_ms(gait);
                        let off = off_after(bench, segment, slot_start);
                        assert!(
                            off == Some(full)
                                || off.is_some_and(|t| t < full
                                    && t >= slot_start + MIN_CLIPPED_PULSE_MS
                                    && clip_trip_at(bench, segment, t)),
                            "segment {segment} slot {slot}: off at {off:?}, not {} ms later \
                             nor clipped with a trip ({edges:?})",
                            slot_pulse_ms(gait)
                        );
                    }
                    u8::from(on)
                })
                .collect()
        })
        .collect()
}

#[rustfmt::skip]
const FIG13_SHORT: [[u8; 5]; 5] = [
    [1, 0, 0, 0, 0],
    [0, 1, 0, 0, 0],
    [0, 0, 1, 0, 0],
    [0, 0, 0, 1, 0],
    [0, 0, 0, 0, 1],
];

#[rustfmt::skip]
const FIG13_LONG: [[u8; 5]; 5] = [
    [1, 1, 0, 0, 0],
    [0, 1, 1, 0, 0],
    [0, 0, 1, 1, 0],
    [0, 0, 0, 1, 1],
    [1, 0, 0, 0, 1],
];

fn to_vec(m: &[[u8; 5]; 5]) -> Vec<Vec<u8>> {
    m.iter().map(|r| r.to_vec()).collect()
}

#[test]
fn fig13_short_wave_activation_pattern_on_the_pins() {
    let mut bench = board();
    assert_eq!(
        bench.request(1000, &Request::StartGait(PAPER_SHORT_WAVE)),
        Uplink::Ack
    );
    // keep the link alive while it runs
    for t in (1001..=8500).step_by(1) {
        if t % 500 == 0 {
            bench.request(t, &Request::Heartbeat);
        } else {
            bench.poll(t);
        }
    }
    for cycle in 0..3 {
        assert_eq!(
            activation_matrix(&bench, &PAPER_SHORT_WAVE, 1000, cycle),
            to_vec(&FIG13_SHORT),
            "cycle {cycle}"
        );
    }
    // nothing else ever switched: 5 segments × 3 cycles × (on + off), channels 5‥7 untouched
    assert_eq!(bench.changes().iter().filter(|c| c.tick < 8500).count(), 30);
    assert!(bench.changes().iter().all(|c| c.channel < 5));
    // and one channel at a time
    assert!(
        bench
            .events()
            .iter()
            .all(|e| !matches!(e, Uplink::SafetyTrip(_)))
    );
}

#[test]
fn fig13_long_wave_activation_pattern_on_the_pins() {
    let mut bench = board();
    assert_eq!(
        bench.request(0, &Request::StartGait(PAPER_LONG_WAVE)),
        Uplink::Ack
    );
    for t in 1..=5000 {
        if t % 500 == 250 {
            bench.request(t, &Request::Heartbeat);
        } else {
            bench.poll(t);
        }
    }
    for cycle in 0..2 {
        assert_eq!(
            activation_matrix(&bench, &PAPER_LONG_WAVE, 0, cycle),
            to_vec(&FIG13_LONG),
            "cycle {cycle}"
        );
    }
    // the pattern holds, each contraction's 200 ms split over its two slots: the heat per
    // segment and cycle of the short wave, within the board's protection (no trip)
    assert!(bench.trips().is_empty(), "{:?}", bench.trips());
    // and every edge and trip is where the thermal model puts it, segment by segment
    let config = *bench.fw.config();
    let mut expected_trips = Vec::new();
    for segment in 0..5u8 {
        let mut replay = ChannelReplay::cold(&config, config.limits.heat_budget_ms, 0);
        let starts = pulse_starts(&PAPER_LONG_WAVE, 0, 2, segment);
        let (edges, seg_trips) =
            replay_schedule(&mut replay, &starts, 1000, slot_pulse_ms(&PAPER_LONG_WAVE));
        let seen: Vec<_> = bench
            .edges(usize::from(segment))
            .into_iter()
            .filter(|e| e.0 < 5000)
            .collect();
        assert_eq!(seen, edges, "segment {segment}");
        expected_trips.extend(seg_trips.into_iter().map(|(t, r)| (t, segment, r)));
    }
    expected_trips.sort_by_key(|&(t, c, _)| (t, c));
    assert_eq!(trip_list(&bench), expected_trips);
}

#[test]
fn long_wave_second_pulse_is_clipped_at_the_exact_tick_the_account_reaches_the_budget() {
    let mut bench = board();
    // a host budget of 200 ms: it clips the second pulse before the thermal model would
    bench.set_heat_budget(0, 200);
    assert_eq!(
        bench.request(0, &Request::StartGait(LONG_WAVE_FULL_PULSES)),
        Uplink::Ack
    );
    bench.run_deadlines(999);
    // segment 1 is contracted in slots 0 (t = 0) and 1 (t = 500): 200 ms from cold, then 300
    // ms off, then the second pulse starts with the account at about 134 ms-equivalent
    let tau = Config::ATMEGA88PA.heat_time_constant_ms;
    let budget = 200 * HEAT_ONE_MS;
    let after_first = heat_after(0, 1000, 200, tau);
    let at_second = heat_after(after_first, 0, 300, tau);
    let clip = ms_until_budget(at_second, 1000, budget, 200, tau).unwrap();
    assert!(
        (70..90).contains(&clip),
        "second pulse clipped to {clip} ms"
    );
    assert_eq!(
        bench.edges(1),
        vec![(0, true), (200, false), (500, true), (500 + clip, false)]
    );
    // the cut lands on the last tick at or under the budget: one more ms would pass it
    let at_cut = bench.fw.heat_account_ms(1, Millis(500 + clip)).unwrap();
    assert!(
        at_cut <= 200.0 && at_cut > 199.0,
        "account at the cut {at_cut}"
    );
    assert!(heat_after(at_second, 1000, clip + 1, tau) > budget);
    assert!(heat_trip_at(&bench, 1, 500 + clip));
    // (the thermal bound alone would have let it run longer)
    let model = ThermalModel::new(&Config::PAPER_COIL).unwrap();
    let wire = model.evolve(model.evolve(model.cold(), 1.0, 200), 0.0, 300);
    assert!(model.allowed_on_ms(wire, 1.0, 1.0, 200).0 > clip);
    // segment 2's first pulse (slot 1) is from cold and runs in full
    assert_eq!(bench.edges(2), vec![(500, true), (700, false)]);
    assert_eq!(bench.fw.counters().trips, 1);
}

#[test]
fn long_wave_second_pulse_is_clipped_at_the_exact_tick_the_wire_bound_reaches_its_limit() {
    // the production board, no host budget: the provisioned thermal model clips
    let mut bench = board();
    assert_eq!(
        bench.request(0, &Request::StartGait(LONG_WAVE_FULL_PULSES)),
        Uplink::Ack
    );
    bench.run_deadlines(999);
    // segment 1: 200 ms from cold (W from −Λ), 300 ms off, then the second pulse
    let model = ThermalModel::new(&Config::PAPER_COIL).unwrap();
    let after_first = model.evolve(model.cold(), 1.0, 200);
    let at_second = model.evolve(after_first, 0.0, 300);
    let (clip, limit) = model.allowed_on_ms(at_second, 1.0, 1.0, 200);
    assert_eq!(limit, Some(ThermalLimit::Wire));
    assert!(
        (160..200).contains(&clip),
        "second pulse clipped to {clip} ms"
    );
    assert_eq!(
        bench.edges(1),
        vec![(0, true), (200, false), (500, true), (500 + clip, false)]
    );
    assert!(trip_at(&bench, 1, TripReason::WireTemperature, 500 + clip));
    // the cut lands on the last tick the wire bound stays at or under 150 °C − margin at the
    // rated 25 °C; one more ms would pass it
    let wire_max = 150.0 - 25.0 - MARGIN_K;
    let (wire_c, _) = bench.fw.thermal_bounds_c(1, Millis(500 + clip)).unwrap();
    assert!(
        wire_c <= 25.0 + wire_max && wire_c > 25.0 + wire_max - 1.0,
        "{wire_c}"
    );
    let at_cut = model.evolve(at_second, 1.0, clip);
    assert_eq!(model.wire_bound_c(at_cut), wire_c);
    assert!(f64::from(model.evolve(at_second, 1.0, clip + 1).wire_k) > wire_max);
    // segment 2's first pulse (slot 1) is from cold and runs in full
    assert_eq!(bench.edges(2), vec![(500, true), (700, false)]);
    assert_eq!(bench.fw.counters().trips, 1);
}

#[test]
fn pure_schedule_matches_fig13() {
    for slot in 0..5u8 {
        for segment in 0..5u8 {
            assert_eq!(
                u8::from(contracts(&PAPER_SHORT_WAVE, slot, segment)),
                FIG13_SHORT[usize::from(slot)][usize::from(segment)]
            );
            assert_eq!(
                u8::from(contracts(&PAPER_LONG_WAVE, slot, segment)),
                FIG13_LONG[usize::from(slot)][usize::from(segment)]
            );
        }
    }
}

#[test]
fn backward_wave_travels_from_the_last_segment() {
    let mut bench = board();
    let gait = short_wave(5, 1000, 100, Duty::FULL, Direction::Backward, Some(1));
    bench.request(0, &Request::StartGait(gait));
    bench.run_deadlines(1000);
    let first_on: Vec<u32> = (0..5).map(|s| bench.edges(s)[0].0).collect();
    assert_eq!(first_on, vec![800, 600, 400, 200, 0]);
}

#[test]
fn general_gait_with_two_waves() {
    let mut bench = board();
    // 6 segments, N_w = 2, l_w = 1: slot k contracts k and k + 3
    let gait = Gait {
        waves: 2,
        wave_length: 1,
        segments: 6,
        period_ms: 1200,
        pulse_ms: 50,
        duty: Duty::FULL,
        direction: Direction::Forward,
        cycles: Some(1),
    };
    assert_eq!(bench.request(0, &Request::StartGait(gait)), Uplink::Ack);
    bench.run_deadlines(1200);
    for segment in 0..6usize {
        let slot = u32::try_from(segment % 3).unwrap();
        let edges = bench.edges(segment);
        assert_eq!(edges[0], (slot * 200, true), "segment {segment}");
        assert_eq!(edges[1], (slot * 200 + 50, false));
        assert_eq!(edges[2], ((slot + 3) * 200, true));
    }
}

#[test]
fn slot_starts_never_drift_with_uneven_slot_lengths() {
    let mut bench = board();
    // 1000 / 3 is not whole: slots at 0, 333, 666 of every cycle
    let gait = short_wave(3, 1000, 10, Duty::FULL, Direction::Forward, Some(3));
    bench.request(0, &Request::StartGait(gait));
    bench.run_deadlines(3000);
    let starts: Vec<u32> = (0..3)
        .flat_map(|s| bench.edges(s))
        .filter(|e| e.1)
        .map(|e| e.0)
        .collect();
    let mut sorted = starts.clone();
    sorted.sort_unstable();
    assert_eq!(
        sorted,
        vec![0, 333, 666, 1000, 1333, 1666, 2000, 2333, 2666]
    );
}

#[test]
fn finite_gait_reports_done_after_its_last_cycle() {
    let mut bench = board();
    let gait = short_wave(5, 1000, 100, Duty::FULL, Direction::Forward, Some(2));
    bench.request(0, &Request::StartGait(gait));
    bench.run_every_ms(1, 1999);
    assert_eq!(bench.fw.gait_phase(), Some(GaitPhase { cycle: 1, slot: 4 }));
    assert!(
        !bench
            .events()
            .contains(&Uplink::GaitDone(GaitDone { cycles: 2 }))
    );
    bench.poll(2000);
    assert!(
        bench
            .events()
            .contains(&Uplink::GaitDone(GaitDone { cycles: 2 }))
    );
    assert_eq!(bench.fw.gait_phase(), None);
    assert_eq!(bench.changes().len(), 20);
}

#[test]
fn stop_gait_switches_its_channels_off_now() {
    let mut bench = board();
    bench.request(0, &Request::StartGait(PAPER_LONG_WAVE));
    bench.run_every_ms(1, 550);
    assert!(bench.on(1) && bench.on(2));
    assert_eq!(bench.request(550, &Request::StopGait), Uplink::Ack);
    assert!(!bench.on(1) && !bench.on(2));
    bench.run_deadlines(3000);
    assert_eq!(bench.edges(2), vec![(500, true), (550, false)]);
    assert_eq!(bench.fw.gait_phase(), None);
}

#[test]
fn gait_requests_are_validated() {
    let mut bench = board();
    let ok = PAPER_SHORT_WAVE;
    let start = |g: Gait| Request::StartGait(g);
    let mut b = ok;
    b.waves = 0;
    assert_eq!(
        bench.request(0, &start(b)),
        Uplink::Nack(ErrorCode::InvalidArgument)
    );
    b = ok;
    b.period_ms = 4;
    assert_eq!(
        bench.request(0, &start(b)),
        Uplink::Nack(ErrorCode::InvalidArgument)
    );
    b = ok;
    b.cycles = Some(0);
    assert_eq!(
        bench.request(0, &start(b)),
        Uplink::Nack(ErrorCode::InvalidArgument)
    );
    b = ok;
    b.segments = 9;
    assert_eq!(
        bench.request(0, &start(b)),
        Uplink::Nack(ErrorCode::UnknownChannel)
    );
    b = ok;
    b.pulse_ms = 2001;
    b.period_ms = 20_000;
    assert_eq!(
        bench.request(0, &start(b)),
        refused(ErrorCode::LimitExceeded, LimitKind::MaxOnTime, 2000, 2000)
    );
    b = ok;
    b.duty = Duty::from_raw_permille(1001);
    assert_eq!(
        bench.request(0, &start(b)),
        refused(ErrorCode::LimitExceeded, LimitKind::MaxDuty, 1000, 1000)
    );
    // 2 waves × 2 segments = 4 on at once > 3
    b = Gait {
        waves: 2,
        wave_length: 2,
        segments: 8,
        ..ok
    };
    assert_eq!(
        bench.request(0, &start(b)),
        refused(ErrorCode::ChannelBudget, LimitKind::MaxChannelsOn, 3, 3)
    );
    // long wave pulses a segment in consecutive 500 ms slots: 450 + 100 ms cool-down > 500;
    // the schedule leaves it 50 ms off
    b = long_wave(5, 2500, 450, Duty::FULL, Direction::Forward, None);
    assert_eq!(
        bench.request(0, &start(b)),
        refused(ErrorCode::CoolingDown, LimitKind::MinCooldown, 100, 50)
    );
    assert!(bench.changes().is_empty());
    assert_eq!(bench.request(0, &start(ok)), Uplink::Ack);
    assert_eq!(bench.request(0, &start(ok)), Uplink::Nack(ErrorCode::Busy));
}

#[test]
fn manual_pulses_on_gait_channels_are_busy_others_allowed() {
    let mut bench = board();
    bench.request(0, &Request::StartGait(PAPER_SHORT_WAVE));
    let pulse = |c| {
        Request::Pulse(Pulse {
            channel: c,
            duration_ms: 100,
            duty: Duty::FULL,
        })
    };
    assert_eq!(bench.request(100, &pulse(3)), Uplink::Nack(ErrorCode::Busy));
    assert_eq!(bench.request(100, &pulse(6)), Uplink::Ack);
}

#[test]
fn gait_pulses_over_the_heat_budget_are_clipped_and_reported_gait_goes_on() {
    let mut bench = board();
    // one segment, a 200 ms full-duty pulse every 500 ms (average duty 0.4, well above what a
    // 150 ms host budget sustains): every pulse starts on time, and each one that would pass the
    // budget ends exactly when the account reaches it
    bench.set_heat_budget(0, 150);
    let gait = short_wave(1, 500, 200, Duty::FULL, Direction::Forward, Some(8));
    assert_eq!(bench.request(0, &Request::StartGait(gait)), Uplink::Ack);
    bench.run_deadlines(4000);
    let tau = Config::ATMEGA88PA.heat_time_constant_ms;
    let budget = 150 * HEAT_ONE_MS;
    // independent replay of the account over the expected schedule
    let mut heat = 0u32;
    let mut last_off = 0u32;
    let mut expected = Vec::new();
    let mut clipped = Vec::new();
    let mut replay = ChannelReplay::cold(bench.fw.config(), 150, 0);
    for k in 0..8u32 {
        let start = 500 * k;
        // the heat account is what binds, not the thermal bound (which allows longer)
        let (thermal_ms, _, heat_ms) = replay.headroom(start, 1000, 200);
        assert!(
            heat_ms < thermal_ms,
            "pulse {k}: heat {heat_ms} thermal {thermal_ms}"
        );
        replay.gait_pulse(start, 1000, 200);
        heat = heat_after(heat, 0, start - last_off, tau);
        let on = ms_until_budget(heat, 1000, budget, 200, tau).unwrap();
        assert_eq!(on, heat_ms);
        assert!(on >= MIN_CLIPPED_PULSE_MS);
        if on < 200 {
            clipped.push(start + on);
        }
        heat = heat_after(heat, 1000, on, tau);
        assert!(heat <= budget);
        last_off = start + on;
        expected.extend([(start, true), (start + on, false)]);
    }
    assert_eq!(bench.edges(0), expected);
    assert!(clipped.len() >= 6, "{expected:?}");
    let heat_trips: Vec<u32> = bench
        .trips()
        .iter()
        .filter(|t| t.channel == 0 && t.reason == TripReason::HeatBudget)
        .map(|t| t.timestamp_ms)
        .collect();
    assert_eq!(heat_trips, clipped);
    assert_eq!(
        bench.fw.counters().trips,
        u32::try_from(clipped.len()).unwrap()
    );
    assert!(
        bench
            .events()
            .contains(&Uplink::GaitDone(GaitDone { cycles: 8 }))
    );
}

#[test]
fn gait_pulse_with_too_little_headroom_is_skipped_and_reported() {
    let mut bench = board();
    let no_cooldown = common::limits_with(bench.limits(), |l| {
        l.min_cooldown_ms = 0;
        l.heat_budget_ms = 200;
    });
    assert_eq!(
        bench.request(0, &Request::SetLimits(no_cooldown)),
        Uplink::Limits(no_cooldown)
    );
    // heat segment 0 to the budget with a request pulse (223 ms from cold)
    assert_eq!(
        bench.request(
            0,
            &Request::Pulse(Pulse {
                channel: 0,
                duration_ms: 223,
                duty: Duty::FULL
            })
        ),
        Uplink::Ack
    );
    bench.run_deadlines(223);
    // start the gait at the first tick where between 1 and MIN_CLIPPED_PULSE_MS − 1 ms of
    // headroom has leaked back
    let tau = Config::ATMEGA88PA.heat_time_constant_ms;
    let budget = 200 * HEAT_ONE_MS;
    let at_end = heat_after(0, 1000, 223, tau);
    let headroom =
        |t: u32| ms_until_budget(heat_after(at_end, 0, t - 223, tau), 1000, budget, 200, tau);
    let start = (224..400)
        .find(|&t| headroom(t).is_some_and(|ms| (1..MIN_CLIPPED_PULSE_MS).contains(&ms)))
        .unwrap();
    let gait = short_wave(1, 1000, 200, Duty::FULL, Direction::Forward, Some(2));
    assert_eq!(bench.request(start, &Request::StartGait(gait)), Uplink::Ack);
    bench.run_deadlines(start + 999);
    assert_eq!(bench.edges(0), vec![(0, true), (223, false)], "skipped");
    assert!(heat_trip_at(&bench, 0, start));
    assert!(bench.fw.gait_phase().is_some(), "the gait goes on");
    // a cycle later the account has leaked: the next pulse runs (clipped or not)
    bench.run_deadlines(start + 1100);
    assert_eq!(bench.edges(0)[2], (start + 1000, true));
    assert!(bench.fw.counters().trips >= 1);
}

#[test]
fn a_very_late_poll_skips_missed_cycles_and_keeps_the_schedule() {
    let mut bench = board();
    let gait = short_wave(5, 1000, 100, Duty::FULL, Direction::Forward, None);
    bench.request(0, &Request::StartGait(gait));
    bench.poll(4210); // cycles 0‥3 missed entirely, cycle 4 slot 1 (4200) due
    assert_eq!(bench.fw.gait_phase(), Some(GaitPhase { cycle: 4, slot: 1 }));
    assert!(bench.on(1));
    bench.run_deadlines(4999);
    // slot 1 started late, at the poll; slot 0 (4000) was skipped as its successor was due
    assert_eq!(bench.edges(1), vec![(4210, true), (4310, false)]);
    // (slot 0 of cycle 0 started with the request; its end, due at 100, lands on this poll)
    assert_eq!(bench.edges(0), vec![(0, true), (4210, false)]);
    // back on schedule: slot 4 of cycle 4 at 4800
    assert_eq!(bench.edges(4), vec![(4800, true), (4900, false)]);
}

#[test]
fn a_late_poll_on_a_finite_gait_finishes_it_with_its_cycle_count() {
    let mut bench = board();
    let gait = short_wave(5, 1000, 100, Duty::FULL, Direction::Forward, Some(3));
    bench.request(0, &Request::StartGait(gait));
    bench.poll(4500);
    assert!(
        bench
            .events()
            .contains(&Uplink::GaitDone(GaitDone { cycles: 3 }))
    );
    assert_eq!(bench.fw.gait_phase(), None);
    assert_eq!(bench.fw.channels_on(), 0);
}

/// wire-format §8.7's formula and its worked example: wave starts `(k + ⌊w·S/W⌋) mod S`, slot
/// starts `⌊k·P/S⌋`, backward = the whole pattern mirrored.
#[test]
fn the_documented_schedule_formula_and_example_hold() {
    use meshworm_firmware::gait::{contracts, slot_offset_ms};
    let gait = |waves, wave_length, segments, period_ms, direction| Gait {
        waves,
        wave_length,
        segments,
        period_ms,
        pulse_ms: 50,
        duty: Duty::FULL,
        direction,
        cycles: None,
    };
    let set = |g: &Gait, slot| -> Vec<u8> {
        (0..g.segments).filter(|&s| contracts(g, slot, s)).collect()
    };
    let forward = gait(2, 1, 5, 2500, Direction::Forward);
    assert_eq!(set(&forward, 0), vec![0, 2]);
    assert_eq!(set(&forward, 4), vec![1, 4]);
    let backward = gait(2, 1, 5, 2500, Direction::Backward);
    assert_eq!(set(&backward, 0), vec![2, 4]);
    for slot in 0..5 {
        let mirrored: Vec<u8> = set(&forward, slot).iter().map(|s| 4 - s).rev().collect();
        assert_eq!(set(&backward, slot), mirrored, "slot {slot}");
    }
    // the formula itself, for every small shape
    for segments in 1u8..=9 {
        for waves in 1..=segments {
            for wave_length in 1..=segments / waves {
                let g = gait(waves, wave_length, segments, 1000, Direction::Forward);
                for slot in 0..segments {
                    let s = u32::from(segments);
                    let mut want: Vec<u8> = (0..u32::from(waves))
                        .flat_map(|w| {
                            let start = (u32::from(slot) + w * s / u32::from(waves)) % s;
                            (0..u32::from(wave_length)).map(move |i| ((start + i) % s) as u8)
                        })
                        .collect();
                    want.sort_unstable();
                    want.dedup();
                    assert_eq!(set(&g, slot), want, "{g:?} slot {slot}");
                }
            }
        }
    }
    let three = gait(1, 1, 3, 1000, Direction::Forward);
    assert_eq!(
        (0..3)
            .map(|k| slot_offset_ms(&three, k))
            .collect::<Vec<_>>(),
        vec![0, 333, 666]
    );
}

/// The gait planner ([`GaitPlan`]) is the plan the firmware follows: on the pins, tick by tick,
/// for gaits the interlocks never clip (a backward double wave with overlapping pulses too).
#[test]
fn the_pins_follow_the_gait_planner_tick_by_tick() {
    use meshworm_firmware::gait::{GaitPlan, wave};
    let gaits = [
        short_wave(5, 2500, 100, Duty::FULL, Direction::Forward, Some(2)),
        wave(2, 1, 6, 3000, 80, Duty::FULL, Direction::Backward, Some(2)),
        short_wave(3, 1001, 150, Duty::FULL, Direction::Forward, Some(2)),
    ];
    for gait in gaits {
        let mut bench = board();
        let start = 1000;
        assert_eq!(bench.request(start, &Request::StartGait(gait)), Uplink::Ack);
        let plan = GaitPlan::of(&gait);
        let end = start + 2 * u32::from(gait.period_ms);
        for t in start..end {
            if t % 500 == 0 {
                bench.request(t, &Request::Heartbeat);
            } else {
                bench.poll(t);
            }
            for segment in 0..gait.segments {
                assert_eq!(
                    bench.on(usize::from(segment)),
                    plan.is_on(u64::from(t - start), segment),
                    "{gait:?}: segment {segment} at {t}"
                );
            }
        }
        assert!(
            bench
                .events()
                .iter()
                .all(|e| !matches!(e, Uplink::SafetyTrip(_))),
            "{gait:?} was clipped"
        );
    }
}

/// `next_switch` finds every edge `is_on` has, and no other instant but slot starts.
#[test]
fn the_planner_s_next_switch_lands_on_every_edge() {
    use meshworm_firmware::gait::{GaitPlan, wave};
    let gait = wave(1, 2, 5, 2500, 700, Duty::FULL, Direction::Forward, None);
    let plan = GaitPlan::of(&gait);
    let mut t = 0;
    let mut switches = Vec::new();
    while t < 5000 {
        t = plan.next_switch(t);
        switches.push(t);
    }
    for k in 1..5000u64 {
        let changed = (0..5).any(|s| plan.is_on(k, s) != plan.is_on(k - 1, s));
        if changed {
            assert!(switches.contains(&k), "edge at {k} missed");
        }
    }
    // slot starts and pulse ends only: the 700 ms contraction is driven 350 ms in each of
    // its two slots (slot_pulse_ms)
    assert_eq!(meshworm_firmware::gait::slot_pulse_ms(&gait), 350);
    assert!(switches.iter().all(|&s| s % 500 == 0 || s % 500 == 350));
}
