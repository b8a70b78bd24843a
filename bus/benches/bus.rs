//! Costs on the sending and receiving hot paths: the fault decision per (message, receiver),
//! a faulted broadcast through iceoryx2 to 8 inboxes in one process, and inbox release order.
//!
//! `cargo bench -p bus --bench bus -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;

use bus::faults::{FaultConfig, FaultInjector, FaultModel, MessageKind};
use bus::wire::{ALL_AGENTS, AgentSet, Coordination, agent_bit};
use bus::{BusNode, WakeHint};
use criterion::{Criterion, criterion_group, criterion_main};
use scenario::time::{SimDuration, SimTime};

fn fault_plan(c: &mut Criterion) {
    let none = FaultModel::none();
    let mut inj = FaultInjector::new(&none, 1, 0);
    c.bench_function("faults/plan_no_rules", |b| {
        b.iter(|| black_box(inj.plan(black_box(MessageKind::Offer), 3, SimTime(0))))
    });
    let model =
        FaultConfig::from_options(Some(0.3), Some(0.5), Some("50ms:10ms")).unwrap().validate().unwrap();
    let mut inj = FaultInjector::new(&model, 1, 0);
    c.bench_function("faults/plan_loss_ackloss_latency", |b| {
        b.iter(|| black_box(inj.plan(black_box(MessageKind::Ack), 3, SimTime(0))))
    });
}

fn broadcast(c: &mut Criterion) {
    let run = (u64::from(std::process::id()) << 12) | 0xb0;
    let sender = BusNode::open(run, 0).expect("node");
    let mut out = sender.lane_publisher::<Coordination>().expect("publisher");
    let receivers: Vec<BusNode> = (1..=8).map(|me| BusNode::open(run, me).expect("node")).collect();
    let mut inboxes: Vec<_> =
        receivers.iter().map(|r| r.lane_inbox::<Coordination>(agent_bit(0)).expect("inbox")).collect();
    let mask = (1..=8).fold(AgentSet::EMPTY, |m, a| m | agent_bit(a)) & ALL_AGENTS;
    let msg = Coordination::Announce { task: 3, attempt: 1, offer: 2.5 };
    let mut t = 0u64;
    let mut deliver = |injector: &mut FaultInjector| {
        t += 100_000;
        let now = SimTime(t);
        let next = now + SimDuration(100_000);
        let report = out.send_with_faults(injector, &msg, mask, now, next).expect("send");
        let mut n = 0;
        for inbox in inboxes.iter_mut() {
            n += inbox
                .drain_ready(next + SimDuration::from_secs(1), WakeHint::EVERYTHING, |m| {
                    black_box(m);
                })
                .expect("drain");
        }
        black_box((report, n))
    };
    let none = FaultModel::none();
    let mut clean = FaultInjector::new(&none, 1, 0);
    c.bench_function("bus/broadcast_to_8_inboxes_no_faults", |b| b.iter(|| deliver(&mut clean)));
    let jitter = FaultConfig::from_options(Some(0.1), None, Some("50ms:20ms")).unwrap().validate().unwrap();
    let mut faulty = FaultInjector::new(&jitter, 1, 0);
    c.bench_function("bus/broadcast_to_8_inboxes_loss_jitter", |b| b.iter(|| deliver(&mut faulty)));
    drop(inboxes);
    drop(out);
    drop(receivers);
    drop(sender);
    let _ = bus::cleanup::remove_run(run);
}

criterion_group!(benches, fault_plan, broadcast);
criterion_main!(benches);
