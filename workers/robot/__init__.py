"""The robot side: the CM730 / Dynamixel protocol-1.0 link, the serial plant and robot worker, and the
fake robot that speaks the same protocol on a pseudo-terminal.

Layers (each its own module): `protocol1` (pure codec) → `registers` (maps, units) → `driver` (pyserial,
the 100 Hz cycle) → `attitude` + `serial_plant` (the gait's Plant, watchdog, safe stop) → `real_trial` +
`worker` + `cli` (safety rules, `simreal worker robot`). The fake robot: `fake_devices` (control tables,
protocol behaviour) → `emulated` (tables ↔ physics, IMU model) with `pybullet_backend` / `physics_process`
→ `fake_robot` + `fake_cli` (pty server, `simreal fake-robot`); `gap` (the reality gap), `direct`
(faster-than-real-time evaluation), `bench` (`simreal bench serial`), `gap_grid` (ε(x) on a grid).
"""
