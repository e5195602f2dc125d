"""Car physics sanity: throttle, steering direction, braking, reversing, skidding, stability."""

import math

import numpy as np
import pymunk
import pytest

from drivesim.car import Car, CarParams

DT = 1 / 60


def make_car(friction=1.0, speed=0.0, heading=0.0):
    space = pymunk.Space()
    car = Car(space, friction=friction)
    car.reset(0.0, 0.0, heading, speed=speed)
    return car


def run(car, steer, throttle, seconds):
    car.set_controls(steer, throttle)
    for _ in range(int(round(seconds / DT))):
        car.substep(DT)


def test_car_has_real_size_and_mass():
    p = CarParams()
    assert 4.0 <= p.length <= 5.0 and 1.6 <= p.width <= 2.0
    assert 1200 <= p.mass <= 1500
    assert math.degrees(p.max_steer) == pytest.approx(30.0)
    car = make_car()
    assert car.body.mass == pytest.approx(p.mass)


def test_throttle_accelerates_forward_and_coasting_slows():
    car = make_car()
    run(car, 0.0, 1.0, 3.0)
    v3 = car.speed
    assert 8.0 < v3 < 20.0  # about 4-5 m/s^2 from standstill
    x, y = car.position
    assert x > 10.0 and abs(y) < 1e-6
    run(car, 0.0, 1.0, 3.0)
    assert car.speed > v3
    v = car.speed
    run(car, 0.0, 0.0, 3.0)  # drag and rolling resistance
    assert 0.0 < car.speed < v


def test_half_throttle_accelerates_less():
    a, b = make_car(), make_car()
    run(a, 0.0, 1.0, 2.0)
    run(b, 0.0, 0.5, 2.0)
    assert 0 < b.speed < a.speed


def test_positive_steering_turns_left_negative_right():
    left, right = make_car(speed=10.0), make_car(speed=10.0)
    run(left, 1.0, 0.2, 1.0)
    run(right, -1.0, 0.2, 1.0)
    assert left.heading > 0.3 and left.position[1] > 0.5
    assert right.heading < -0.3 and right.position[1] < -0.5


def test_steering_is_rate_limited_and_capped():
    car = make_car(speed=5.0)
    car.set_controls(1.0, 0.0)
    car.substep(DT)
    assert car.steer == pytest.approx(CarParams().steer_rate * DT)
    run(car, 1.0, 0.0, 1.0)
    assert car.steer == pytest.approx(CarParams().max_steer)


def test_low_speed_turn_follows_the_bicycle_model():
    car = make_car(speed=5.0)
    run(car, 1.0, 0.05, 1.0)  # reach full lock
    v = car.speed
    w0 = car.body.angular_velocity
    kinematic = v * math.tan(CarParams().max_steer) / CarParams().wheelbase
    assert w0 == pytest.approx(kinematic, rel=0.1)
    assert abs(car.front_slip) < 0.05 and abs(car.rear_slip) < 0.05  # the tyres hold at 5 m/s
    assert not car.skidding


def test_braking_slows_then_reverses():
    car = make_car(speed=25.0)
    run(car, 0.0, -1.0, 2.0)
    assert 0.0 < car.speed < 10.0  # about 9 m/s^2
    speeds = []
    for _ in range(200):
        run(car, 0.0, -1.0, DT)
        speeds.append(car.speed)
        if car.speed <= 0.0:
            break
    assert speeds[-1] == pytest.approx(0.0, abs=0.1)
    assert all(a > b for a, b in zip(speeds, speeds[1:]))  # monotonic deceleration
    x_stop = car.position[0]
    run(car, 0.0, -1.0, 3.0)  # keep pressing: now it reverses
    assert car.speed < -2.0
    assert car.speed >= -CarParams().max_reverse_speed - 0.5
    assert car.position[0] < x_stop


def test_coasting_stops_without_reversing():
    car = make_car(speed=2.0)
    run(car, 0.0, 0.0, 20.0)
    assert car.speed == 0.0
    x = car.position[0]
    run(car, 0.0, 0.0, 2.0)
    assert car.position[0] == pytest.approx(x)


def test_braking_distance_is_plausible():
    car = make_car(speed=27.8)  # 100 km/h
    car.set_controls(0.0, -1.0)
    for _ in range(2000):
        car.substep(DT)
        if car.speed <= 0.0:
            break
    assert 35.0 < car.position[0] < 60.0  # real cars: about 36-45 m


def test_tight_turn_at_speed_skids():
    car = make_car(speed=25.0)
    run(car, 1.0, 0.0, 1.0)
    v = math.hypot(*car.body.velocity)
    w = car.body.angular_velocity
    kinematic = car.speed * math.tan(car.steer) / CarParams().wheelbase
    assert car.skidding and abs(car.front_slip) > 2.0  # the front tyres slide: understeer
    assert w < 0.5 * kinematic  # it does not turn as tightly as the wheels point
    # the lateral acceleration stays within the grip budget
    assert v * abs(w) < 1.3 * 9.81


def test_less_friction_skids_more():
    dry, ice = make_car(friction=1.0, speed=15.0), make_car(friction=0.3, speed=15.0)
    run(dry, 1.0, 0.0, 1.0)
    run(ice, 1.0, 0.0, 1.0)
    assert abs(ice.front_slip) > abs(dry.front_slip)
    assert ice.heading < dry.heading
    assert not make_car(speed=15.0).skidding


def test_speed_is_capped_and_state_stays_finite():
    car = make_car(speed=200.0)
    car.substep(DT)
    assert math.hypot(*car.body.velocity) <= CarParams().max_speed + 1e-6
    rng = np.random.default_rng(0)
    for _ in range(3000):
        car.set_controls(*rng.uniform(-1, 1, 2))
        car.substep(DT)
    x, y = car.position
    assert math.isfinite(x) and math.isfinite(y) and math.isfinite(car.heading)


def test_braking_hard_in_a_bend_unloads_the_rear_and_it_slides():
    def corner(brake):
        car = make_car(speed=20.0)
        run(car, 0.4, 0.0, 0.6)
        worst = 0.0
        car.set_controls(0.4, -1.0 if brake else 0.0)
        for _ in range(60):
            car.substep(DT)
            worst = max(worst, abs(car.rear_slip))
        return worst, car.heading

    rear_braking, yaw_braking = corner(True)
    rear_coasting, yaw_coasting = corner(False)
    assert rear_coasting < 0.1  # the rear holds while coasting round
    assert rear_braking > 2.0 and yaw_braking > yaw_coasting  # the tail steps out
