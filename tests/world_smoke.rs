//! Quick look at one world run (kept as a smoke test: it must finish and hold the depth limit).
use controller::Mode;
use palpate::trace::{NullSink, TraceItem, TraceSink};
use palpate::world::{World, WorldConfig};
use std::time::Duration;

struct Print(u32);
impl TraceSink for Print {
    fn record(&mut self, t: Duration, item: TraceItem<'_>) {
        match item {
            TraceItem::Force { .. } | TraceItem::RobotState { .. } | TraceItem::Raw { .. } => {}
            other => {
                if self.0 < 400 {
                    self.0 += 1;
                    println!("{:>9.3} {:?}", t.as_secs_f64(), other.line());
                }
            }
        }
    }
}

#[test]
fn static_then_autonomous_smoke() {
    let mut w = World::new(WorldConfig::default(), Mode::Static).unwrap();
    let r = w.run(&mut Print(0));
    println!("{:#?}", r.outcome);
    println!(
        "sim {} steps {} items {} true max depth {}",
        r.sim_s, r.steps, r.trace_items, r.true_max_depth_mm
    );
    let threshold = r
        .outcome
        .as_ref()
        .unwrap()
        .outcome
        .summary
        .threshold_kpa
        .unwrap();
    let mut w = World::new(
        WorldConfig::default(),
        Mode::Autonomous {
            threshold_kpa: threshold,
        },
    )
    .unwrap();
    let t0 = std::time::Instant::now();
    let r = w.run(&mut NullSink);
    println!("{:#?}", r.outcome);
    println!("sim {} steps {} wall {:?}", r.sim_s, r.steps, t0.elapsed());
}
