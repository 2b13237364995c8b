"""Procedural part-labelled household objects (z up, metres), randomized per seed.

Every family returns a list of labelled parts; each part carries the one affordance a person would
name for touching it there (a mug's handle is ``grasp``, its inside ``contain``, its rim
``pourable``, its wall ``wrap_grasp``). The outside of a closed vessel (kettle, teapot, pedal bin) is its
wall, ``wrap_grasp``, as a mug's is: ``contain`` is only a surface a hand in it would block (was the whole
kettle body, so "pour" kept a kettle's body free and only its handle was holdable). Families cover all 18
OpenAD affordances.
"""
import numpy as np

from .shapes import arc, box, cylinder, ellipsoid, lathe, lathe_parts, prism, tube


def _u(rng, low, high):
    return float(rng.uniform(low, high))


def _container_shell(rng, radius_bottom, radius_top, height, wall, inner_label='contain',
                     outer_label='wrap_grasp', rim_label='pourable', bottom_label='none', bulge=0.0):
    """Open-topped lathe shell: outer wall, rim, inner wall and floor, outer bottom."""
    zs = np.linspace(0.0, height, 8)
    radii = radius_bottom + (radius_top - radius_bottom) * zs / height + bulge * np.sin(np.pi * zs / height)
    outer = np.stack([radii, zs], axis=-1)
    inner = np.stack([np.maximum(radii - wall, 1e-3), np.maximum(zs, wall)], axis=-1)[::-1]
    return lathe_parts([
        (np.array([[0.0, 0.0], [radius_bottom, 0.0]]), bottom_label),
        (outer, outer_label),
        (np.array([outer[-1], inner[0]]), rim_label),
        (np.vstack([inner, [[0.0, wall]]]), inner_label),
    ])


def mug(rng):
    """Cylindrical mug with a C-shaped side handle."""
    r, h = _u(rng, 0.03, 0.05), _u(rng, 0.07, 0.12)
    parts = _container_shell(rng, r * _u(rng, 0.85, 1.0), r, h, _u(rng, 0.003, 0.006))
    handle_r = _u(rng, 0.25, 0.4) * h
    path = arc([r, 0.0, h * _u(rng, 0.45, 0.55)], handle_r, -80, 80, 'xz')
    path[:, 0] = r - 0.003 + (path[:, 0] - r) * _u(rng, 0.7, 1.3)
    return parts + [tube(path, _u(rng, 0.004, 0.008), 'grasp')]


def cup(rng):
    """Tapered drinking cup or glass without a handle."""
    r_top, h = _u(rng, 0.03, 0.05), _u(rng, 0.07, 0.14)
    return _container_shell(rng, r_top * _u(rng, 0.6, 0.95), r_top, h, _u(rng, 0.002, 0.005))


def bowl(rng):
    """Hemispherical bowl on a foot ring."""
    r, h = _u(rng, 0.06, 0.11), _u(rng, 0.04, 0.08)
    t = np.linspace(0.0, np.pi / 2, 10)
    foot_r, wall = r * _u(rng, 0.3, 0.5), _u(rng, 0.003, 0.007)
    outer = np.stack([foot_r + (r - foot_r) * np.sin(t), h * (1 - np.cos(t))], axis=-1)
    inner = np.stack([np.maximum(outer[:, 0] - wall, 1e-3), np.maximum(outer[:, 1], wall)], axis=-1)[::-1]
    return lathe_parts([
        (np.array([[0.0, 0.0], [foot_r, 0.0]]), 'none'),
        (outer, 'wrap_grasp'),
        (np.array([outer[-1], inner[0]]), 'pourable'),
        (np.vstack([inner, [[0.0, wall]]]), 'contain'),
    ])


def vase(rng):
    """Bulging vase: narrow neck, wide belly."""
    r, h = _u(rng, 0.03, 0.06), _u(rng, 0.12, 0.25)
    return _container_shell(rng, r * _u(rng, 0.7, 1.0), r * _u(rng, 0.5, 0.8), h, 0.004,
                            bulge=r * _u(rng, 0.3, 0.7))


def bottle(rng):
    """Bottle: body to hold, shoulder and neck to pour from, screw cap to open."""
    r, body_h = _u(rng, 0.025, 0.045), _u(rng, 0.1, 0.2)
    neck_r, neck_h = r * _u(rng, 0.3, 0.5), _u(rng, 0.02, 0.05)
    shoulder_h = _u(rng, 0.02, 0.05)
    top = body_h + shoulder_h + neck_h
    cap_h = _u(rng, 0.012, 0.025)
    return lathe_parts([
        (np.array([[0.0, 0.0], [r, 0.0]]), 'none'),
        (np.array([[r, 0.0], [r, body_h]]), 'wrap_grasp'),
        (np.array([[r, body_h], [neck_r, body_h + shoulder_h], [neck_r, top]]), 'pourable'),
        (np.array([[neck_r * 1.15, top], [neck_r * 1.15, top + cap_h], [0.0, top + cap_h]]), 'openable'),
    ])


def spray_bottle(rng):
    """Spray bottle: body, trigger to press, head to hold."""
    parts = bottle(rng)[:2]
    r = float(parts[1][0].bounds[1, 0])
    body_h = float(parts[1][0].bounds[1, 2])
    head_h, head_l = _u(rng, 0.03, 0.05), _u(rng, 0.05, 0.08)
    parts.append(cylinder(r * 0.5, 0.02, [0, 0, body_h + 0.01], 'openable'))
    parts.append(box([head_l, 0.025, head_h], [head_l / 2 - 0.015, 0, body_h + 0.02 + head_h / 2], 'grasp'))
    parts.append(cylinder(0.006, 0.015, [head_l - 0.008, 0, body_h + 0.02 + head_h * 0.7], 'none', axis='x'))
    parts.append(box([0.01, 0.015, head_h * 0.9], [head_l * 0.55, 0, body_h + 0.02 - head_h * 0.3], 'press'))
    return parts


def pan(rng):
    """Frying pan: shallow shell, long handle."""
    r, h = _u(rng, 0.08, 0.14), _u(rng, 0.025, 0.05)
    parts = _container_shell(rng, r * 0.85, r, h, 0.004, outer_label='none')
    length = _u(rng, 1.0, 1.8) * r
    path = np.stack([np.linspace(r * 0.95, r + length, 12), np.zeros(12),
                     h * 0.8 + np.linspace(0, length * _u(rng, 0.0, 0.25), 12)], axis=-1)
    return parts + [tube(path, _u(rng, 0.007, 0.012), 'grasp')]


def kettle(rng, teapot: bool = False):
    """Kettle (top handle) or teapot (side handle): body, lid, knob, spout, handle."""
    r, h = _u(rng, 0.06, 0.09), _u(rng, 0.08, 0.16)
    if teapot:
        h *= 0.7
    zs = np.linspace(0.0, h, 8)
    radii = r * (1 + _u(rng, 0.0, 0.2) * np.sin(np.pi * zs / h)) - r * 0.25 * zs / h
    lid_r = radii[-1]
    parts = lathe_parts([
        (np.array([[0.0, 0.0], [radii[0], 0.0]]), 'none'),
        (np.stack([radii, zs], axis=-1), 'wrap_grasp'),
        (np.array([[lid_r, h], [lid_r * 0.6, h + 0.012], [0.0, h + 0.015]]), 'openable'),
    ])
    parts.append(ellipsoid([0.012, 0.012, 0.01], [0, 0, h + 0.02], 'openable'))
    spout_z = h * _u(rng, 0.2, 0.4)
    spout = np.stack([np.linspace(r * 0.9, r * 1.7, 10), np.zeros(10),
                      spout_z + np.linspace(0, h * _u(rng, 0.5, 0.8), 10) ** 1.0], axis=-1)
    parts.append(tube(spout, _u(rng, 0.006, 0.012), 'pourable'))
    if teapot:
        path = arc([-r, 0, h * 0.5], h * 0.35, 100, 260, 'xz')
    else:
        path = arc([0, 0, h], r * 0.7, 10, 170, 'xz')
    return parts + [tube(path, _u(rng, 0.006, 0.01), 'grasp')]


def knife(rng):
    """Kitchen knife: handle, edge to cut, tip to stab (along +y)."""
    handle_l, blade_l = _u(rng, 0.08, 0.12), _u(rng, 0.1, 0.2)
    width, thick = _u(rng, 0.015, 0.04), _u(rng, 0.012, 0.02)
    tip = blade_l * _u(rng, 0.15, 0.25)
    blade = [(0.0, 0.0), (width, 0.0), (width * 0.8, blade_l - tip), (0.0, blade_l)]
    parts = [box([width * 0.8, handle_l, thick], [width * 0.45, -handle_l / 2, 0], 'grasp')]
    parts.append(prism([(x, y) for x, y in blade if y < blade_l - tip + 1e-9] +
                       [(width * 0.4, blade_l - tip)], 0.002, 'cut'))
    parts.append(prism([(0.0, blade_l - tip), (width * 0.8, blade_l - tip), (0.0, blade_l)], 0.002, 'stab'))
    return parts


def scissors(rng):
    """Scissors: two finger loops to hold, blades to cut, tips to stab."""
    blade_l, loop_r = _u(rng, 0.06, 0.11), _u(rng, 0.012, 0.022)
    parts = []
    for side in (-1.0, 1.0):
        spread = side * _u(rng, 0.004, 0.012)
        parts.append(prism([(spread, 0.0), (spread + side * 0.008, 0.0), (spread * 0.5, -blade_l * 0.8)],
                           0.003, 'cut', z_center=side * 0.002))
        parts.append(prism([(spread * 0.5, -blade_l * 0.8), (spread * 0.5 + side * 0.003, -blade_l * 0.8),
                            (spread * 0.3, -blade_l)], 0.003, 'stab', z_center=side * 0.002))
        loop = arc([side * (loop_r + 0.004), loop_r * 1.6, 0], loop_r, 0, 360, 'xy', steps=28)
        parts.append(tube(loop, 0.003, 'grasp', sides=8))
    parts.append(cylinder(0.005, 0.01, [0, 0, 0], 'none'))
    return parts


def hammer(rng):
    """Hammer: handle to hold, head (no OpenAD affordance: none)."""
    handle_l, head_l = _u(rng, 0.2, 0.33), _u(rng, 0.08, 0.14)
    parts = [cylinder(_u(rng, 0.01, 0.016), handle_l, [0, 0, handle_l / 2], 'grasp')]
    parts.append(box([head_l, _u(rng, 0.02, 0.03), _u(rng, 0.02, 0.035)], [0, 0, handle_l], 'none'))
    return parts


def door_knob(rng):
    """Door knob: rosette plate and stem (none), knob to turn open."""
    plate_r, stem_l = _u(rng, 0.025, 0.04), _u(rng, 0.02, 0.04)
    knob = _u(rng, 0.022, 0.032)
    return [cylinder(plate_r, 0.008, [0, 0, 0.004], 'none'),
            cylinder(_u(rng, 0.008, 0.012), stem_l, [0, 0, 0.008 + stem_l / 2], 'none'),
            ellipsoid([knob, knob, knob * _u(rng, 0.5, 0.8)], [0, 0, 0.008 + stem_l + knob * 0.4],
                      'openable')]


def toothbrush(rng):
    """Toothbrush: long handle, bristle head (none)."""
    handle_l = _u(rng, 0.12, 0.16)
    return [box([0.012, handle_l, 0.008], [0, handle_l / 2, 0], 'grasp'),
            box([0.012, 0.025, 0.005], [0, handle_l + 0.012, 0], 'none'),
            box([0.01, 0.022, _u(rng, 0.008, 0.012)], [0, handle_l + 0.012, 0.008], 'none')]


def flashlight(rng):
    """Flashlight: barrel to wrap, switch to press, lamp head (none), tail cap to open."""
    r, body_l = _u(rng, 0.012, 0.02), _u(rng, 0.08, 0.16)
    head_r = r * _u(rng, 1.1, 1.6)
    parts = lathe_parts([
        (np.array([[0.0, 0.0], [r, 0.0], [r, 0.015]]), 'openable'),
        (np.array([[r, 0.015], [r, body_l]]), 'wrap_grasp'),
        (np.array([[r, body_l], [head_r, body_l + 0.02], [head_r, body_l + 0.035], [0.0, body_l + 0.035]]),
         'none'),
    ])
    return parts + [box([0.008, 0.006, 0.012], [0, r + 0.002, body_l * 0.75], 'press')]


def squeeze_tube(rng):
    """Toothpaste or lotion tube: body to press, cap to open, crimped end (none)."""
    r, length = _u(rng, 0.015, 0.025), _u(rng, 0.12, 0.2)
    parts = lathe_parts([
        (np.array([[r * 0.6, 0.0], [r, 0.02], [r, length]]), 'press'),
        (np.array([[r, length], [r * 0.4, length + 0.01]]), 'none'),
    ])
    for mesh, _ in parts:
        mesh.apply_scale([1.0, _u(rng, 0.4, 0.7), 1.0])  # tubes are flattened, not round
    parts.append(cylinder(r * 0.45, 0.015, [0, 0, length + 0.017], 'openable'))
    parts.append(box([r * 1.9, 0.003, 0.01], [0, 0, 0.0], 'none'))
    return parts


def bag(rng):
    """Shopping bag or basket: body to contain, handles to lift."""
    w, d, h = _u(rng, 0.2, 0.35), _u(rng, 0.08, 0.15), _u(rng, 0.2, 0.35)
    parts = [box([w, d, h], [0, 0, h / 2], 'contain')]
    for y in (-d / 2, d / 2):
        parts.append(tube(arc([0, y, h], w * 0.3, 0, 180, 'xz'), 0.006, 'lift'))
    return parts


def chair(rng):
    """Chair: seat to sit on, backrest that supports, legs to move it by."""
    s, seat_h = _u(rng, 0.4, 0.5), _u(rng, 0.4, 0.5)
    parts = [box([s, s, 0.04], [0, 0, seat_h], 'sittable'),
             box([s, 0.04, _u(rng, 0.35, 0.5)], [0, -s / 2, seat_h + 0.22], 'support')]
    for x in (-1, 1):
        for y in (-1, 1):
            leg_center = [x * (s / 2 - 0.03), y * (s / 2 - 0.03), seat_h / 2]
            parts.append(box([0.04, 0.04, seat_h], leg_center, 'move'))
    return parts


def table(rng):
    """Table: top that supports things, legs to move it by."""
    w, d, h = _u(rng, 0.6, 1.2), _u(rng, 0.5, 0.8), _u(rng, 0.6, 0.8)
    parts = [box([w, d, 0.04], [0, 0, h], 'support')]
    for x in (-1, 1):
        for y in (-1, 1):
            parts.append(box([0.05, 0.05, h], [x * (w / 2 - 0.05), y * (d / 2 - 0.05), h / 2], 'move'))
    return parts


def bed(rng):
    """Bed: mattress to lie on, edge to sit on, headboard (support), frame (none)."""
    w, length = _u(rng, 0.9, 1.6), _u(rng, 1.9, 2.1)
    parts = [box([w, length, 0.2], [0, 0, 0.4], 'layable'),
             box([w + 0.02, 0.1, 0.2], [0, length / 2 - 0.05, 0.4], 'sittable')]
    parts.append(box([w, 0.06, 0.6], [0, -length / 2 - 0.03, 0.6], 'support'))
    parts.append(box([w, length, 0.3], [0, 0, 0.15], 'none'))
    return parts


def laptop(rng):
    """Laptop: screen to display, keyboard to press, base (none)."""
    w, d = _u(rng, 0.28, 0.38), _u(rng, 0.2, 0.26)
    angle = np.radians(_u(rng, 95, 130))
    rotation = np.array([[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]])
    hinge = np.array([0, -d / 2, 0.02])
    screen_center = hinge + rotation @ np.array([0, d / 2, 0.0])
    return [box([w, d, 0.02], [0, 0, 0.01], 'none'),
            box([w * 0.9, d * 0.5, 0.004], [0, d * 0.1, 0.021], 'press'),
            box([w, d, 0.008], screen_center, 'display', rotation=rotation)]


def headphones(rng):
    """Headphones: ear cups to listen, headband to wear."""
    r = _u(rng, 0.07, 0.1)
    cup = [ellipsoid([0.02, 0.04, 0.045], [side * r, 0, 0], 'listen') for side in (-1, 1)]
    return cup + [tube(arc([0, 0, 0.02], r, 5, 175, 'xz'), 0.01, 'wear')]


def hat(rng):
    """Hat: crown to wear, brim to grasp."""
    r, h = _u(rng, 0.08, 0.1), _u(rng, 0.08, 0.14)
    brim = r * _u(rng, 1.3, 1.8)
    return lathe_parts([
        (np.array([[brim, 0.0], [r, 0.0]]), 'grasp'),
        (np.array([[r, 0.0], [r * 0.95, h], [0.0, h + 0.01]]), 'wear'),
    ])


def drawer(rng):
    """Cabinet drawer: front to open, handle to pull, carcass (none)."""
    w, d, h = _u(rng, 0.3, 0.6), _u(rng, 0.3, 0.5), _u(rng, 0.15, 0.3)
    return [box([w, d, h], [0, 0, h / 2], 'none'),
            box([w * 0.95, 0.02, h * 0.9], [0, d / 2 + 0.01, h / 2], 'openable'),
            tube(arc([0, d / 2 + 0.02, h / 2], w * 0.15, 0, 180, 'xy'), 0.006, 'pull')]


def door(rng):
    """Door: leaf to push, handle to pull, frame (none)."""
    w, h = _u(rng, 0.7, 0.9), _u(rng, 1.9, 2.1)
    return [box([w, 0.04, h], [0, 0, h / 2], 'pushable'),
            box([w + 0.1, 0.06, 0.05], [0, 0, h + 0.025], 'none'),
            box([0.14, 0.02, 0.025], [w / 2 - 0.1, 0.04, h * 0.48], 'pull')]


def trash_can(rng):
    """Pedal bin: body to wrap, lid to open, pedal to press."""
    r, h = _u(rng, 0.1, 0.16), _u(rng, 0.25, 0.4)
    parts = lathe_parts([
        (np.array([[0.0, 0.0], [r, 0.0]]), 'none'),
        (np.array([[r, 0.0], [r * 1.05, h]]), 'wrap_grasp'),
        (np.array([[r * 1.07, h], [r * 0.8, h + 0.03], [0.0, h + 0.04]]), 'openable'),
    ])
    return parts + [box([0.08, 0.05, 0.015], [0, r + 0.025, 0.02], 'press')]


def wine_glass(rng):
    """Wine glass: foot (none), stem to hold, bowl wall to wrap, inside to contain, rim to drink from."""
    foot_r, stem_h = _u(rng, 0.03, 0.045), _u(rng, 0.05, 0.1)
    stem_r, bowl_r, bowl_h = _u(rng, 0.003, 0.006), _u(rng, 0.035, 0.05), _u(rng, 0.06, 0.1)
    wall = _u(rng, 0.002, 0.003)
    t = np.linspace(0.0, 1.0, 9)
    radii = stem_r + (bowl_r - stem_r) * np.sin(t * np.pi / 2) ** 0.7
    outer = np.stack([radii, stem_h + bowl_h * t], axis=-1)
    inner = np.stack([np.maximum(outer[:, 0] - wall, 1e-3), np.maximum(outer[:, 1], stem_h + wall * 3)],
                     axis=-1)[::-1]
    return lathe_parts([
        (np.array([[0.0, 0.0], [foot_r, 0.0], [foot_r * 0.9, 0.004], [stem_r, 0.008]]), 'none'),
        (np.array([[stem_r, 0.008], [stem_r, stem_h]]), 'grasp'),
        (outer, 'wrap_grasp'),
        (np.array([outer[-1], inner[0]]), 'pourable'),
        (np.vstack([inner, [[0.0, stem_h + wall * 3]]]), 'contain'),
    ])


def pitcher(rng):
    """Pitcher or jug: wall to wrap, inside to contain, rim with a lip to pour from, side handle."""
    r, h = _u(rng, 0.045, 0.075), _u(rng, 0.14, 0.24)
    parts = _container_shell(rng, r * _u(rng, 0.85, 1.05), r * _u(rng, 0.8, 1.0), h, _u(rng, 0.003, 0.005),
                             bulge=r * _u(rng, 0.0, 0.25))
    lip = np.stack([r * np.array([0.75, 1.15, 1.35]), np.zeros(3), h * np.array([0.92, 0.97, 1.02])], axis=-1)
    parts.append(tube(lip, _u(rng, 0.008, 0.014), 'pourable', sides=8))
    path = arc([-r, 0.0, h * 0.55], h * _u(rng, 0.25, 0.35), 100, 260, 'xz')
    return parts + [tube(path, _u(rng, 0.006, 0.01), 'grasp')]


def jar(rng):
    """Jar: body to wrap, screw lid to open, bottom (none)."""
    r, h = _u(rng, 0.03, 0.06), _u(rng, 0.06, 0.14)
    lid_h = _u(rng, 0.012, 0.025)
    return lathe_parts([
        (np.array([[0.0, 0.0], [r, 0.0]]), 'none'),
        (np.array([[r, 0.0], [r, h * 0.9], [r * 0.9, h]]), 'wrap_grasp'),
        (np.array([[r * 1.02, h], [r * 1.02, h + lid_h], [0.0, h + lid_h]]), 'openable'),
    ])


def ladle(rng):
    """Ladle or spoon: long handle to hold, bowl to scoop (contain); a spoon is a small ladle."""
    length, bowl_r = _u(rng, 0.14, 0.3), _u(rng, 0.02, 0.045)
    rise = np.linspace(0.0, length * 0.25, 10) ** 1.5 * 3
    path = np.stack([np.zeros(10), np.linspace(0.0, length, 10), rise], axis=-1)
    handle = tube(path, _u(rng, 0.004, 0.007), 'grasp', sides=8)
    bowl = ellipsoid([bowl_r, bowl_r * _u(rng, 1.0, 1.4), bowl_r * 0.45], [0, -bowl_r * 0.9, 0], 'contain')
    return [handle, bowl]


def spatula(rng):
    """Spatula or turner: handle to hold, flat blade that supports the food."""
    handle_l, blade_l, blade_w = _u(rng, 0.12, 0.18), _u(rng, 0.07, 0.11), _u(rng, 0.05, 0.08)
    return [box([0.018, handle_l, 0.012], [0, handle_l / 2, 0], 'grasp'),
            box([0.012, 0.03, 0.006], [0, -0.012, 0], 'none'),
            box([blade_w, blade_l, 0.003], [0, -0.027 - blade_l / 2, -0.004], 'support')]


def screwdriver(rng):
    """Screwdriver: handle to hold, shaft and tip (press into the screw)."""
    handle_l, shaft_l = _u(rng, 0.08, 0.12), _u(rng, 0.06, 0.15)
    handle_r, shaft_r = _u(rng, 0.01, 0.018), _u(rng, 0.002, 0.004)
    return [cylinder(handle_r, handle_l, [0, 0, handle_l / 2], 'grasp'),
            cylinder(shaft_r, shaft_l, [0, 0, handle_l + shaft_l / 2], 'none'),
            cylinder(shaft_r * 1.2, 0.008, [0, 0, handle_l + shaft_l + 0.004], 'press')]


def saucepan(rng):
    """Saucepan: deep pot (outside none), inside to contain, rim, long handle, lid to open."""
    r, h = _u(rng, 0.07, 0.11), _u(rng, 0.07, 0.12)
    parts = _container_shell(rng, r, r, h, 0.003, outer_label='none')
    length = _u(rng, 1.2, 1.8) * r
    path = np.stack([np.linspace(r * 0.95, r + length, 10), np.zeros(10),
                     h * 0.85 + np.linspace(0, length * 0.15, 10)], axis=-1)
    parts.append(tube(path, _u(rng, 0.008, 0.012), 'grasp'))
    if rng.random() < 0.5:
        lid = np.array([[r * 1.02, h + 0.002], [r * 0.5, h + 0.015], [0.0, h + 0.018]])
        parts.append(lathe(lid, 'openable'))
    return parts


FAMILIES = {
    'mug': mug, 'cup': cup, 'bowl': bowl, 'vase': vase, 'bottle': bottle, 'spray_bottle': spray_bottle,
    'pan': pan, 'kettle': kettle, 'teapot': lambda rng: kettle(rng, teapot=True), 'knife': knife,
    'scissors': scissors, 'hammer': hammer, 'door_knob': door_knob, 'toothbrush': toothbrush,
    'flashlight': flashlight, 'squeeze_tube': squeeze_tube, 'bag': bag, 'chair': chair, 'table': table,
    'bed': bed, 'laptop': laptop, 'headphones': headphones, 'hat': hat, 'drawer': drawer, 'door': door,
    'trash_can': trash_can, 'wine_glass': wine_glass, 'pitcher': pitcher, 'jar': jar, 'ladle': ladle,
    'spatula': spatula, 'screwdriver': screwdriver, 'saucepan': saucepan,
}


def make_object(family: str, rng: np.random.Generator) -> list:
    """Return the labelled parts of one randomized object of ``family``."""
    if family not in FAMILIES:
        raise KeyError(f'unknown object family {family!r}; known: {sorted(FAMILIES)}')
    return FAMILIES[family](rng)


__all__ = ['FAMILIES', 'make_object', 'lathe']
