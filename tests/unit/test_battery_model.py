"""The plant's Li-Po pack (vehicles/battery.py; the battery PHM of Theilliol,
Zhang, Chamseddine et al.) and its faults: driven directly,
no flight. The battery model's acceptance: charge bookkeeping to the cut-off, the charge left
below the cut-off, the R_int I sag and the RC relaxation, the OCV fit, ageing, a weak cell and
the power-module faults."""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from ftcstack.config import BatteryConfig, ConfigError, load_airframe
from ftcstack.harness.scenario import load_scenario, world_from_scenario
from ftcstack.topics import ActuatorCommand
from vehicles.base import BatteryWorld, WorldConfig
from vehicles.battery import (CHEN_C_TS_F, CHEN_R_SERIES_OHM, CHEN_R_TS_OHM, OCV_DATA,
                              OCV_FIT_MAX_ERROR_V, OCV_FIT_ORDER, OCV_FULL_V, OVERDISCHARGE_SOC,
                              LipoPack, fit_ocv, ocv_cell_v, pack_ageing)
from ftcstack.harness.failure_injection import spec_from_mavlink
from vehicles.faults import FaultKind, FaultSpec, FaultTarget, parse_fault
from vehicles.multirotor import MultirotorPlant
from vehicles.sensors import PowerModuleSensor, SensorFault

CUTOFF_A = 10.0


def default_pack_config() -> BatteryConfig:
    """The issue's default pack: 4S 6200 mAh 25 C, 3.5-4.2 V per cell (the X8's)."""
    cfg = load_airframe("octo_x8_coax").battery
    assert (cfg.cells, cfg.capacity_mah, cfg.c_rating) == (4, 6200, 25)
    assert (cfg.cell_v_empty, cfg.cell_v_full) == (3.5, 4.2)
    return cfg


def discharge_to_cutoff(pack: LipoPack, current_a: float, cutoff_v: float, dt_s: float = 1.0
                        ) -> tuple[float, float]:
    """Constant current until the terminal voltage under that current reaches ``cutoff_v``
    (the first step at or below it; the pack integrates a held current exactly). Returns
    (time s, charge delivered C = integral of I dt)."""
    t = 0.0
    assert pack.terminal_voltage(current_a) > cutoff_v
    while pack.terminal_voltage(current_a) > cutoff_v:
        pack.step(current_a, dt_s)
        t += dt_s
        assert t < 1e6
    return t, current_a * t


# --------------------------------------------------------------------------- OCV fit


def test_ocv_fit_reproduces_the_source_table_and_is_the_config_default():
    coeffs, ln = fit_ocv()
    cfg = BatteryConfig(cells=4, capacity_mah=6200, c_rating=25, internal_resistance_ohm=0.025)
    # the shipped defaults are this fit (rounded to 1e-6)
    assert len(cfg.ocv_coeffs) == OCV_FIT_ORDER + 1
    np.testing.assert_allclose(cfg.ocv_coeffs, coeffs, atol=1e-6)
    assert cfg.ocv_ln_coeff == pytest.approx(ln, abs=1e-6)
    data = np.array(OCV_DATA)
    err = np.array([ocv_cell_v(s, cfg.ocv_coeffs, cfg.ocv_ln_coeff) for s in data[:, 0]]) - data[:, 1]
    print(f"\nOCV fit (k={OCV_FIT_ORDER} + ln): max |err| {abs(err).max() * 1e3:.1f} mV at SoC "
          f"{data[np.argmax(abs(err)), 0]:.2f}, RMS {np.sqrt(np.mean(err ** 2)) * 1e3:.1f} mV")
    assert abs(err).max() <= OCV_FIT_MAX_ERROR_V          # the stated max error holds ...
    assert abs(err).max() > OCV_FIT_MAX_ERROR_V - 0.002   # ... and is not a loose bound
    assert np.sqrt(np.mean(err ** 2)) < 0.02
    # 4.2 V at SoC 1, monotonic, the range in use (3.5-4.2 V) inside the curve
    assert ocv_cell_v(1.0, cfg.ocv_coeffs, cfg.ocv_ln_coeff) == pytest.approx(OCV_FULL_V, abs=1e-5)
    s = np.linspace(0.0, 1.0, 1001)
    v = np.array([ocv_cell_v(x, cfg.ocv_coeffs, cfg.ocv_ln_coeff) for x in s])
    assert np.all(np.diff(v) > 0.0)
    assert v[0] < 3.5 < 4.2 <= v[-1] + 1e-9
    # the ln term is what makes the knee: without it the same order fits clearly worse
    a = np.column_stack([data[:, 0] ** i for i in range(OCV_FIT_ORDER + 1)])
    poly = np.linalg.lstsq(a, data[:, 1], rcond=None)[0]
    assert abs(a @ poly - data[:, 1]).max() > 1.5 * abs(err).max()
    # the unconstrained fit exists too (pinning V(1) costs little)
    c_free, ln_free = fit_ocv(v_full=None)
    err_free = np.array([ocv_cell_v(x, c_free, ln_free) for x in data[:, 0]]) - data[:, 1]
    assert abs(err_free).max() < abs(err).max()


def test_rc_defaults_follow_chen_rincon_mora_scaled_to_the_pack():
    cfg = default_pack_config()
    assert cfg.rc_resistance_ohm == pytest.approx(
        cfg.internal_resistance_ohm * CHEN_R_TS_OHM / CHEN_R_SERIES_OHM, rel=0.01)
    assert cfg.rc_resistance_ohm * cfg.rc_capacitance_f == pytest.approx(
        CHEN_R_TS_OHM * CHEN_C_TS_F, rel=0.01)
    for name in ("quad_x4", "hexa_x6"):
        b = load_airframe(name).battery
        assert b.rc_resistance_ohm == pytest.approx(b.internal_resistance_ohm * 0.627, rel=0.01)
        assert b.rc_resistance_ohm * b.rc_capacitance_f == pytest.approx(32.85, rel=0.01)


def test_bad_ocv_coefficients_are_a_config_error(tmp_path: Path):
    src = Path(__file__).resolve().parents[2] / "configs" / "vehicles" / "quad_x4.yaml"
    text = src.read_text().replace("  avionics_current_a: 0.5\n",
                                   "  avionics_current_a: 0.5\n  ocv_coeffs: [4.2, -1.0]\n")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(ConfigError, match="battery.ocv_coeffs"):
        load_airframe(bad)


# --------------------------------------------------------------------------- discharge


def test_constant_10a_discharge_to_the_cutoff_charge_balance_and_charge_left():
    cfg = default_pack_config()
    pack = LipoPack(cfg, initial_soc=1.0)
    cutoff = cfg.cells * cfg.cell_v_empty                      # 14.0 V under the load
    t, q = discharge_to_cutoff(pack, CUTOFF_A, cutoff)
    drop_c = (1.0 - pack.soc) * pack.capacity_ah * 3600.0
    left = pack.soc
    print(f"\n10 A from full: cut-off {cutoff:.1f} V after {t / 60:.1f} min, delivered "
          f"{q / 3.6:.0f} mAh = SoC drop x capacity {drop_c / 3.6:.0f} mAh; charge left below the "
          f"cut-off {left * 100:.1f} % ({left * cfg.capacity_mah:.0f} mAh)")
    assert q == pytest.approx(drop_c, rel=0.01)
    assert pack.charge_drawn_c == pytest.approx(q, rel=1e-9)
    # a Li-Po stopped at 3.5 V/cell under ~1.6 C keeps a few percent: the OCV at the cut-off is
    # 3.5 V + (R_int + R_d) I / cells = 3.60 V, which the fitted cell reaches at ~8 % SoC (the
    # table: 3.593 V at 7 %); assert 3-10 %
    assert 0.03 < left < 0.10
    # the stop is where the circuit says: OCV(SoC) - V_d - R I = 3.5 V per cell
    vd_ss = cfg.rc_resistance_ohm * CUTOFF_A
    ocv_at_cut = (cutoff + (cfg.internal_resistance_ohm) * CUTOFF_A + pack.v_d) / cfg.cells
    assert pack.v_d == pytest.approx(vd_ss, rel=1e-6)          # RC branch settled after ~35 min
    assert ocv_cell_v(left, cfg.ocv_coeffs, cfg.ocv_ln_coeff) == pytest.approx(ocv_at_cut, abs=0.01)
    # below the cut-off the pack keeps delivering (the stack decides), SoC clipped at 0 while
    # the voltage collapses within the last OVERDISCHARGE_SOC of charge
    while pack.soc > 0.0:
        pack.step(CUTOFF_A, 1.0)
    assert pack.terminal_voltage(CUTOFF_A) < cfg.cells * 3.3
    for _ in range(int(OVERDISCHARGE_SOC * pack.capacity_ah * 3600.0 / CUTOFF_A) + 5):
        pack.step(CUTOFF_A, 1.0)
    assert pack.soc == 0.0
    assert pack.open_circuit_voltage() == 0.0
    assert pack.terminal_voltage(CUTOFF_A) < 0.0        # the plant clamps the bus at 0 V


def test_current_step_sags_by_r_int_i_then_relaxes_with_rd_cd():
    cfg = default_pack_config()
    pack = LipoPack(cfg, initial_soc=0.6)
    i = 30.0
    v_rest = pack.terminal_voltage(0.0)
    v_loaded = pack.terminal_voltage(i)                 # at the step, before V_d moves
    assert (v_rest - v_loaded) == pytest.approx(cfg.internal_resistance_ohm * i, rel=1e-9)
    tau = cfg.rc_resistance_ohm * cfg.rc_capacitance_f
    # under the load: V = OCV(SoC(t)) - R_d I (1 - exp(-t/tau)) - R_int I
    dt = 0.002
    for k in range(1, 30001):                           # 60 s at the plant's substep
        pack.step(i, dt)
        if k % 5000 == 0:
            t = k * dt
            vd = cfg.rc_resistance_ohm * i * (1.0 - math.exp(-t / tau))
            assert pack.v_d == pytest.approx(vd, rel=1e-9)
            assert pack.terminal_voltage(i) == pytest.approx(
                pack.open_circuit_voltage() - vd - cfg.internal_resistance_ohm * i, rel=1e-12)
    soc = pack.soc
    assert (0.6 - soc) * pack.capacity_ah * 3600.0 == pytest.approx(i * 60.0, rel=1e-9)
    # the load removed: the terminal voltage jumps up by R_int I, then V_d decays exp(-t / tau)
    vd0 = pack.v_d
    assert pack.terminal_voltage(0.0) - pack.terminal_voltage(i) == pytest.approx(
        cfg.internal_resistance_ohm * i, rel=1e-9)
    ocv = pack.open_circuit_voltage()
    for t_check in (10.0, 32.85, 100.0):
        p2 = copy.deepcopy(pack)                        # the same state, then at rest
        n = int(round(t_check / 0.01))
        for _ in range(n):
            p2.step(0.0, 0.01)
        rel = (ocv - p2.terminal_voltage(0.0)) / vd0
        assert rel == pytest.approx(math.exp(-n * 0.01 / tau), rel=1e-9)
        assert p2.soc == soc
    assert tau == pytest.approx(32.85, rel=0.01)


# --------------------------------------------------------------------------- ageing, weak cell


def test_aged_pack_delivers_its_soh_of_the_charge_with_more_resistance():
    cfg = default_pack_config()
    new, aged = LipoPack(cfg, 1.0), LipoPack(cfg, 1.0, soh=0.8)
    assert aged.soh == pytest.approx(0.8) and aged.capacity_ah == pytest.approx(0.8 * 6.2)
    soh, factor = pack_ageing(cfg, 0.8)
    assert factor == pytest.approx(1.0 + 3.0 * 0.2)          # g / f = 3: R x 1.6 at SoH 0.8
    assert aged.internal_resistance_ohm == pytest.approx(1.6 * cfg.internal_resistance_ohm)
    # to SoC 0 the aged pack gives 0.8 of the charge
    q = []
    for p in (new, aged):
        n = 0
        while p.soc > 0.0:
            p.step(CUTOFF_A, 1.0)
            n += 1
        q.append(n * CUTOFF_A)
    assert q[1] / q[0] == pytest.approx(0.8, abs=2e-3)
    # to the cut-off it gives less than 0.8 (its larger resistance reaches 3.5 V/cell sooner)
    cut = cfg.cells * cfg.cell_v_empty
    _, q_new = discharge_to_cutoff(LipoPack(cfg, 1.0), CUTOFF_A, cut)
    _, q_aged = discharge_to_cutoff(LipoPack(cfg, 1.0, soh=0.8), CUTOFF_A, cut)
    print(f"\naged pack (SoH 0.8) to the cut-off at 10 A: {q_aged / q_new:.3f} of the new pack's charge")
    assert 0.7 < q_aged / q_new < 0.8
    # cycle-based ageing is the same rule: 400 cycles -> SoH 0.8, R x 1.6
    by_cycles = LipoPack(cfg, 1.0, cycles=400)
    assert by_cycles.soh == pytest.approx(0.8)
    assert by_cycles.internal_resistance_ohm == pytest.approx(aged.internal_resistance_ohm)
    with pytest.raises(ValueError, match="SoH"):
        LipoPack(cfg, 1.0, cycles=2000)


def test_weak_cell_lowers_the_delivered_charge_and_shows_in_its_cell_voltage():
    cfg = default_pack_config()
    cut = cfg.cells * cfg.cell_v_empty
    _, q_ok = discharge_to_cutoff(LipoPack(cfg, 1.0), CUTOFF_A, cut)
    weak = LipoPack(cfg, 1.0)
    weak.set_weak_cell(2, 0.7)
    assert weak.has_fault and weak.capacity_ah == pytest.approx(0.7 * 6.2)
    r_cell = cfg.internal_resistance_ohm / 4
    assert weak.internal_resistance_ohm == pytest.approx(r_cell * 3 + r_cell * (1 + 3 * 0.3))
    for _ in range(900):                                # 15 min at 10 A
        weak.step(CUTOFF_A, 1.0)
    cells = weak.cell_voltages(CUTOFF_A)
    others = np.delete(cells, 1)
    assert np.ptp(others) < 1e-12                       # the healthy cells stay identical
    assert cells[1] < others.min() - 0.05               # the weak one sags ahead
    assert weak.terminal_voltage(CUTOFF_A) == pytest.approx(cells.sum(), rel=1e-12)
    assert weak.soc == pytest.approx(weak.cell_soc[1]) and weak.cell_soc[1] < weak.cell_soc[0]
    weak2 = LipoPack(cfg, 1.0)
    weak2.set_weak_cell(2, 0.7)
    _, q_weak = discharge_to_cutoff(weak2, CUTOFF_A, cut)
    print(f"\nweak cell 2 (capacity 0.7): {q_weak / q_ok:.3f} of the healthy pack's charge to the cut-off")
    assert q_weak < 0.8 * q_ok
    # clearing restores the cell, the SoC fractions kept
    weak.set_weak_cell(2, None)
    assert not weak.has_fault and weak.capacity_ah == pytest.approx(6.2)
    with pytest.raises(ValueError):
        weak.set_weak_cell(5, 0.5)
    with pytest.raises(ValueError):
        weak.set_weak_cell(1, 0.0)


def test_capacity_loss_removes_that_share_of_the_remaining_charge():
    cfg = default_pack_config()
    p = LipoPack(cfg, 0.5)
    v_before = p.terminal_voltage(0.0)
    p.capacity_loss(0.25)
    assert p.soc == 0.5 and p.terminal_voltage(0.0) == pytest.approx(v_before)   # no OCV jump
    n = 0
    while p.soc > 0.0:
        p.step(CUTOFF_A, 1.0)
        n += 1
    assert n * CUTOFF_A == pytest.approx(0.75 * 0.5 * 6.2 * 3600.0, rel=2e-3)
    assert p.internal_resistance_ohm == pytest.approx(cfg.internal_resistance_ohm / 0.75)


# --------------------------------------------------------------------------- power module, plant


def test_power_module_gain_and_offset_faults_scale_and_shift_the_reading():
    def pm():
        return PowerModuleSensor(4, np.random.default_rng(np.random.SeedSequence(3)))
    ok, gain, off = pm(), pm(), pm()
    gain.set_fault(SensorFault(FaultKind.GAIN, 0.0, vector=(1.0, 1.05)))
    off.set_fault(SensorFault(FaultKind.OFFSET, 0.0, vector=(-0.2, 0.5)))
    for k in range(50):
        v, i = 15.5 - 0.01 * k, 20.0 + 0.1 * k
        a, b, c = (s.sample(k * 10000, v, i) for s in (ok, gain, off))
        assert b.current_a == pytest.approx(1.05 * a.current_a, rel=1e-12)
        assert b.voltage_v == a.voltage_v
        assert c.current_a == pytest.approx(a.current_a + 0.5, rel=1e-12)
        assert c.voltage_v == pytest.approx(a.voltage_v - 0.2, rel=1e-12)
    with pytest.raises(ValueError):
        ok.set_fault(SensorFault(FaultKind.STUCK, 0.0))


def _plant(world: WorldConfig | None = None, airframe=None) -> MultirotorPlant:
    af = airframe or load_airframe("octo_x8_coax")
    return MultirotorPlant(af, world or WorldConfig(seed=4, exact_plant=True))


def _run(plant: MultirotorPlant, duty: float, seconds: float):
    cmd = ActuatorCommand(0, np.full(plant.n_rotors, duty))
    frames = []
    t = plant.time_us
    for _ in range(int(seconds * 250)):
        t += 4000
        frames.append(plant.step(cmd, t))
    return frames


def test_plant_sensor_gain_fault_and_battery_truth():
    a, b = _plant(), _plant()
    b.apply_fault(FaultSpec(FaultTarget.BATTERY_SENSOR, FaultKind.GAIN, vector=(1.0, 1.05)))
    fa, fb = _run(a, 0.3, 1.0), _run(b, 0.3, 1.0)
    ra = [f.battery for f in fa if f.battery is not None]
    rb = [f.battery for f in fb if f.battery is not None]
    assert len(ra) == len(rb) >= 100                 # 100 Hz
    for x, y in zip(ra, rb):
        assert y.current_a == pytest.approx(1.05 * x.current_a, rel=1e-12)
        assert y.voltage_v == x.voltage_v
    tb = b.truth()
    assert "battery_sensor" in tb.sensor_faults and "battery_sensor" not in a.truth().sensor_faults
    assert tb.battery_current_a == a.truth().battery_current_a        # the world is unchanged
    b.clear_fault(FaultTarget.BATTERY_SENSOR)
    assert b.power.fault is None
    # truth fields of the pack
    tr = a.truth()
    assert tr.battery_soh == 1.0 and tr.battery_capacity_ah == pytest.approx(6.2)
    assert tr.battery_cell_v.shape == (4,)
    assert tr.battery_cell_v.sum() == pytest.approx(tr.battery_voltage_v, rel=1e-4)
    assert tr.battery_ocv_v - tr.battery_v_d_v - a.battery.internal_resistance_ohm * tr.battery_current_a \
        == pytest.approx(tr.battery_voltage_v, rel=1e-4)
    assert 0.0 < tr.battery_v_d_v < a.airframe.battery.rc_resistance_ohm * tr.battery_current_a


def test_plant_world_battery_weak_cell_fault_and_cell_taps():
    af = load_airframe("octo_x8_coax")
    taps = dataclasses.replace(af, sensors=dataclasses.replace(af.sensors, power_cell_taps=True))
    world = WorldConfig(seed=4, exact_plant=True, battery=BatteryWorld(initial_soc=0.9, soh=0.8))
    plant = _plant(world, taps)
    assert plant.battery.soc == 0.9 and plant.truth().battery_soh == pytest.approx(0.8)
    plant.apply_fault(parse_fault("battery:3:weak_cell=0.6"))
    frames = _run(plant, 0.35, 4.0)
    tr = plant.truth()
    assert "battery" in tr.sensor_faults
    assert tr.battery_capacity_ah == pytest.approx(0.8 * 0.6 * 6.2)
    assert np.argmin(tr.battery_cell_v) == 2
    reading = [f.battery for f in frames if f.battery is not None][-1]
    assert reading.cell_voltages_v.shape == (4,)
    np.testing.assert_allclose(reading.cell_voltages_v, tr.battery_cell_v, atol=0.03)
    assert np.argmin(reading.cell_voltages_v) == 2
    plant.clear_fault(FaultTarget.BATTERY, 3)
    assert not plant.battery.has_fault and "battery" not in plant.truth().sensor_faults
    # without taps the cells are NaN, and the pack readings do not depend on the taps
    plain = _plant(world, af)
    plain.apply_fault(parse_fault("battery:3:weak_cell=0.6"))
    f2 = _run(plain, 0.35, 4.0)
    r2 = [f.battery for f in f2 if f.battery is not None][-1]
    assert np.all(np.isnan(r2.cell_voltages_v))
    assert r2.voltage_v == reading.voltage_v and r2.current_a == reading.current_a
    with pytest.raises(ValueError, match="no cell"):
        plain.apply_fault(parse_fault("battery:9:weak_cell=0.5"))


def test_world_battery_validation():
    with pytest.raises(ValueError, match="soh"):
        BatteryWorld(soh=1.2)
    with pytest.raises(ValueError, match="initial_soc"):
        BatteryWorld(initial_soc=-0.1)
    with pytest.raises(ValueError, match="cycles"):
        BatteryWorld(cycles=-3)


# --------------------------------------------------------------------------- fault grammar


def test_battery_fault_grammar_and_mavlink_mapping():
    f = parse_fault("battery:2:weak_cell=0.7@5")
    assert (f.target, f.kind, f.instance, f.value, f.start_s) == (
        FaultTarget.BATTERY, FaultKind.WEAK_CELL, 2, 0.7, 5.0)
    f = parse_fault("battery:capacity_loss=0.2@300")
    assert (f.kind, f.instance, f.value) == (FaultKind.CAPACITY_LOSS, 1, 0.2)
    f = parse_fault("battery_sensor:gain=1,1.05")
    assert (f.target, f.kind, f.vector) == (FaultTarget.BATTERY_SENSOR, FaultKind.GAIN, (1.0, 1.05))
    assert f.describe() == "battery_sensor gain (1, 1.05)"
    assert parse_fault("battery_sensor:offset=0,0.5").vector == (0.0, 0.5)
    for bad, why in (("battery:weak_cell=0.7", "needs a cell"),
                     ("battery:1:weak_cell=1.5", "capacity factor"),
                     ("battery:capacity_loss=1", "fraction"),
                     ("battery_sensor:gain=1.05", "vector V,A"),
                     ("battery_sensor:gain=0,1", "> 0"),
                     ("battery_sensor:2:gain=1,1", "instance")):
        with pytest.raises(ValueError, match=why):
            parse_fault(bad)
    # MAV_CMD_INJECT_FAILURE FAILURE_UNIT_SYSTEM_BATTERY (100), FAILURE_TYPE_WRONG (4)
    s = spec_from_mavlink(100, 4, 0, 0.3, n_motors=8)
    assert (s.target, s.kind, s.value) == (FaultTarget.BATTERY, FaultKind.CAPACITY_LOSS, 0.3)
    s = spec_from_mavlink(100, 4, 1, 0.7, 3.0, n_motors=8)
    assert (s.kind, s.instance, s.value) == (FaultKind.WEAK_CELL, 3, 0.7)
    assert spec_from_mavlink(100, 0, 0, n_motors=8) is None
    from ftcstack.harness.failure_injection import FailureRefused
    with pytest.raises(FailureRefused):
        spec_from_mavlink(100, 1, 0, n_motors=8)          # OFF: a dead bus is not modelled
    with pytest.raises(FailureRefused):
        spec_from_mavlink(100, 4, 0, 1.5, n_motors=8)


def test_scenario_world_battery_block_and_battery_faults(tmp_path: Path):
    text = """name: bat
airframe: octo_x8_coax
world:
  battery: {initial_soc: 0.9, soh: 0.8, cycles: 10}
plan:
  - {do: takeoff, altitude_m: 5}
  - {do: land}
faults:
  - {target: battery_sensor, kind: gain, vector: [1.0, 1.05], at_s: 0}
  - {target: battery, instance: 2, kind: weak_cell, value: 0.7, at_s: 0}
"""
    p = tmp_path / "bat.yaml"
    p.write_text(text)
    sc = load_scenario(p)
    w = world_from_scenario(sc.config, 3)
    assert w.battery == BatteryWorld(initial_soc=0.9, soh=0.8, cycles=10)
    specs = [e.to_spec(0.0) for e in sc.config.faults]
    assert specs[0].vector == (1.0, 1.05) and specs[1].instance == 2
    default = world_from_scenario(dataclasses.replace(
        sc.config, world=dataclasses.replace(sc.config.world, battery=type(sc.config.world.battery)())), 3)
    assert default.battery == BatteryWorld()
    for bad, field in (("soh: 0.8", "soh: 1.8"), ("initial_soc: 0.9", "initial_soc: 2")):
        p.write_text(text.replace(*((bad, field))))
        with pytest.raises(ConfigError, match="world.battery"):
            load_scenario(p)
    p.write_text(text.replace("vector: [1.0, 1.05]", "vector: [1.0, 1.05, 2.0]"))
    with pytest.raises(ConfigError, match="vector"):
        load_scenario(p)
