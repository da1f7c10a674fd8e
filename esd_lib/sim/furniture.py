"""Furniture made of parts: each builder returns an :class:`Item` in a local frame.

Local frame of an item: ``u`` runs along its width (centred on 0, +u to the item's right when
seen from the front), ``v`` runs from its back (v = 0, against a wall) to its front, ``y`` is up.
Parts with the same ``obj`` number form one object instance; an item may hold several objects
(a counter with a sink and a stove, a desk with a laptop).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from esd_lib.sim.classes import METAL, PLAIN


@dataclass
class Part:
    cls: str  # AI2-THOR type of the object this part belongs to
    box: tuple[float, float, float, float, float, float]  # u0, y0, v0, u1, y1, v1 (metres)
    obj: int = 0  # object number inside the item
    shade: float = 1.0  # multiplies the object's colour (door lines, cushions, ...)
    color: tuple[float, float, float] | None = None  # overrides the object's colour
    texture: int | None = None  # overrides the class texture


@dataclass
class Item:
    name: str
    width: float  # along u
    depth: float  # along v
    parts: list[Part] = field(default_factory=list)
    height: float = 0.0  # tallest part, filled in by finish()

    def add(self, cls, u0, y0, v0, u1, y1, v1, obj=0, **kw) -> "Item":
        self.parts.append(Part(cls, (u0, y0, v0, u1, y1, v1), obj, **kw))
        return self

    def finish(self) -> "Item":
        self.height = max(p.box[4] for p in self.parts)
        return self


def _legs(item, cls, w, d, h, t=0.045, inset=0.03, v_off=0.0, obj=0):
    for su in (-1, 1):
        for v in (inset, d - inset - t):
            u = su * (w / 2 - inset) - (t if su > 0 else 0)
            item.add(cls, u, 0, v_off + v, u + t, h, v_off + v + t, obj, shade=0.8)


def table(cls, w, d, h, top=0.04) -> Item:
    """A table: top and four legs (dining, coffee, side tables, desks)."""
    it = Item(cls, w, d).add(cls, -w / 2, h - top, 0, w / 2, h, d)
    _legs(it, cls, w, d, h - top)
    return it.finish()


def chair(w=0.44, d=0.44, cls="Chair") -> Item:
    """Seat, back (at v = 0) and legs; the sitter faces +v."""
    it = Item(cls, w, d).add(cls, -w / 2, 0.42, 0, w / 2, 0.47, d)
    it.add(cls, -w / 2, 0.47, 0, w / 2, 0.92, 0.05, shade=1.1)
    _legs(it, cls, w, d, 0.42, t=0.035)
    return it.finish()


def sofa(rng, w, cls="Sofa", d=0.9) -> Item:
    """Base, seat cushions, back, arms and two pillows (separate Pillow objects)."""
    arm = 0.18
    it = Item(cls, w, d).add(cls, -w / 2, 0.08, 0, w / 2, 0.40, d)
    it.add(cls, -w / 2, 0.40, 0, w / 2, 0.85, 0.22, shade=0.9)
    for s in (-1, 1):
        it.add(cls, s * w / 2 - (arm if s > 0 else 0), 0.40, 0.0, s * w / 2 + (0 if s > 0 else arm), 0.62, d)
    n = max(1, int(round((w - 2 * arm) / 0.65)))
    seat = (w - 2 * arm) / n
    for i in range(n):
        u0 = -w / 2 + arm + i * seat
        it.add(cls, u0 + 0.01, 0.40, 0.22, u0 + seat - 0.01, 0.52, d - 0.02, shade=1.12)
    if cls == "Sofa":
        for k, s in enumerate((-1, 1)):
            u = s * (w / 2 - arm - 0.05) - (0.42 if s > 0 else 0)
            it.add("Pillow", u, 0.52, 0.22, u + 0.42, 0.90, 0.34, obj=1 + k)
    _legs(it, cls, w, d, 0.08, t=0.05)
    return it.finish()


def tv_set(rng, w) -> Item:
    """A TV stand with drawers and a television with a lighter screen panel."""
    it = Item("tv_set", w, 0.45).add("TVStand", -w / 2, 0.05, 0, w / 2, 0.52, 0.45)
    for i in range(3):
        u0 = -w / 2 + 0.03 + i * (w - 0.06) / 3
        it.add("TVStand", u0 + 0.02, 0.1, 0.45, u0 + (w - 0.06) / 3 - 0.02, 0.45, 0.47, shade=0.8)
    tw = min(w - 0.1, rng.uniform(0.9, 1.3))
    it.add("Television", -0.15, 0.52, 0.12, 0.15, 0.6, 0.3, obj=1)
    it.add("Television", -tw / 2, 0.6, 0.18, tw / 2, 0.6 + tw * 0.58, 0.24, obj=1)
    it.add("Television", -tw / 2 + 0.03, 0.63, 0.24, tw / 2 - 0.03, 0.57 + tw * 0.58, 0.25, obj=1, shade=3.0)
    return it.finish()


def floor_lamp() -> Item:
    it = Item("FloorLamp", 0.4, 0.4).add("FloorLamp", -0.15, 0, 0.05, 0.15, 0.03, 0.35, shade=0.5)
    it.add("FloorLamp", -0.02, 0.03, 0.18, 0.02, 1.35, 0.22, shade=0.5, texture=METAL)
    return it.add("FloorLamp", -0.2, 1.3, 0.0, 0.2, 1.7, 0.4).finish()


def house_plant(rng) -> Item:
    pot = (0.55 + 0.25 * rng.random(), 0.32, 0.2)
    it = Item("HousePlant", 0.5, 0.5).add("HousePlant", -0.16, 0, 0.09, 0.16, 0.35, 0.41, color=pot)
    for _ in range(4):
        s = rng.uniform(0.18, 0.32)
        cu, cv, cy = rng.uniform(-0.1, 0.1), rng.uniform(0.15, 0.35), rng.uniform(0.4, 1.0)
        it.add("HousePlant", cu - s / 2, cy, cv - s / 2, cu + s / 2, cy + s, cv + s / 2, shade=rng.uniform(0.8, 1.2))
    return it.finish()


def shelf(rng, w, h=1.6, d=0.35) -> Item:
    """A bookshelf: sides, boards and books (each row of books one Book object)."""
    it = Item("Shelf", w, d)
    for s in (-1, 1):
        it.add("Shelf", s * w / 2 - (0.03 if s > 0 else 0), 0, 0, s * w / 2 + (0 if s > 0 else 0.03), h, d)
    it.add("Shelf", -w / 2, 0, 0, w / 2, h, 0.02, shade=0.8)
    boards = 4
    for i in range(boards + 1):
        y = i * (h - 0.03) / boards
        it.add("Shelf", -w / 2, y, 0, w / 2, y + 0.03, d)
        if i < boards and rng.random() < 0.8:
            u = -w / 2 + 0.05
            while u < w / 2 - 0.1:
                bw = rng.uniform(0.03, 0.07)
                bh = rng.uniform(0.18, (h - 0.03) / boards - 0.06)
                color = tuple(rng.uniform(0.15, 0.8, 3))
                it.add("Book", u, y + 0.03, 0.05, u + bw, y + 0.03 + bh, d - 0.05, obj=1 + i, color=color)
                u += bw + 0.005
    return it.finish()


def bed(rng, w, d=2.0) -> Item:
    blanket = tuple(rng.uniform(0.2, 0.85, 3))
    it = Item("Bed", w, d).add("Bed", -w / 2, 0.1, 0, w / 2, 0.35, d, shade=0.55, texture=PLAIN)
    it.add("Bed", -w / 2, 0, 0, w / 2, 1.05, 0.08, shade=0.5, texture=PLAIN)  # headboard
    it.add("Bed", -w / 2 + 0.02, 0.35, 0.08, w / 2 - 0.02, 0.58, d - 0.02)  # mattress
    it.add("Bed", -w / 2 - 0.01, 0.45, 0.7, w / 2 + 0.01, 0.61, d, color=blanket)
    n = 2 if w > 1.2 else 1
    for k in range(n):
        u0 = -w / 2 + 0.08 + k * (w - 0.16) / n
        it.add("Pillow", u0, 0.58, 0.12, u0 + (w - 0.16) / n - 0.06, 0.72, 0.5, obj=1 + k)
    return it.finish()


def cabinet_body(it, cls, w, h, d, doors, obj=0, y0=0.0):
    """A box with door or drawer fronts drawn as slightly darker panels."""
    it.add(cls, -w / 2, y0, 0, w / 2, y0 + h, d, obj)
    for i in range(doors):
        u0 = -w / 2 + i * w / doors
        it.add(cls, u0 + 0.02, y0 + 0.05, d, u0 + w / doors - 0.02, y0 + h - 0.05, d + 0.015, obj, shade=0.85)
    return it


def dresser(rng, w) -> Item:
    it = Item("Dresser", w, 0.5)
    h = rng.uniform(0.8, 1.05)
    it.add("Dresser", -w / 2, 0, 0, w / 2, h, 0.5)
    rows = 3
    for r in range(rows):
        y0 = 0.05 + r * (h - 0.1) / rows
        it.add("Dresser", -w / 2 + 0.04, y0 + 0.02, 0.5, w / 2 - 0.04, y0 + (h - 0.1) / rows - 0.02, 0.515, shade=0.8)
    return it.finish()


def nightstand(rng) -> Item:
    """AI2-THOR calls a nightstand a SideTable; it carries a lamp or an alarm clock."""
    it = cabinet_body(Item("SideTable", 0.48, 0.42), "SideTable", 0.48, 0.56, 0.42, 1)
    if rng.random() < 0.5:
        it.add("DeskLamp", -0.08, 0.56, 0.12, 0.08, 0.6, 0.28, obj=1, shade=0.6)
        it.add("DeskLamp", -0.015, 0.6, 0.19, 0.015, 0.85, 0.21, obj=1, shade=0.6)
        it.add("DeskLamp", -0.12, 0.8, 0.08, 0.12, 1.0, 0.32, obj=1)
    else:
        it.add("AlarmClock", -0.09, 0.56, 0.15, 0.09, 0.68, 0.24, obj=1)
    return it.finish()


def desk(rng, w) -> Item:
    """A desk with a laptop (and a chair pulled up in front of it)."""
    it = table("Desk", w, 0.62, 0.76)
    it.add("Laptop", -0.18, 0.76, 0.22, 0.18, 0.785, 0.48, obj=1)
    it.add("Laptop", -0.18, 0.785, 0.2, 0.18, 1.02, 0.225, obj=1, shade=0.6)
    c = chair()
    for p in c.parts:  # the chair faces the desk: mirror v and push it to the desk's front
        u0, y0, v0, u1, y1, v1 = p.box
        it.add("Chair", u0, y0, 0.9 - v1, u1, y1, 0.9 - v0, obj=2, shade=p.shade)
    it.depth = 0.9
    return it.finish()


def counter_run(rng, w, with_sink=True, with_stove=True) -> Item:
    """Base cabinets, a countertop, a sink, a stove with burners and an oven, small appliances."""
    it = Item("counter", w, 0.62)
    doors = max(1, int(round(w / 0.5)))
    cabinet_body(it, "Cabinet", w, 0.86, 0.6, doors)
    it.add("CounterTop", -w / 2, 0.86, 0, w / 2, 0.9, 0.63, obj=1)
    slots = list(np.linspace(-w / 2 + 0.4, w / 2 - 0.4, max(2, int(w / 0.6))))
    rng.shuffle(slots)
    if with_sink and slots:
        u = slots.pop()
        it.add("Sink", u - 0.3, 0.84, 0.1, u + 0.3, 0.91, 0.5, obj=2)
        it.add("Sink", u - 0.25, 0.905, 0.15, u + 0.25, 0.912, 0.45, obj=2, shade=0.7)
        it.add("Sink", u - 0.02, 0.9, 0.05, u + 0.02, 1.15, 0.09, obj=2, shade=1.1)
    if with_stove and slots:
        u = slots.pop()
        it.add("StoveBurner", u - 0.3, 0.9, 0.05, u + 0.3, 0.92, 0.58, obj=3, shade=1.3)
        for du in (-0.14, 0.14):
            for dv in (0.18, 0.42):
                it.add("StoveBurner", u + du - 0.07, 0.92, dv - 0.07, u + du + 0.07, 0.935, dv + 0.07, obj=3, shade=0.5)
        it.add("Oven", u - 0.3, 0.08, 0.6, u + 0.3, 0.8, 0.625, obj=4)
        it.add("Oven", u - 0.22, 0.25, 0.625, u + 0.22, 0.65, 0.63, obj=4, shade=0.4)
    gadgets = [("Microwave", 0.5, 0.3, 0.38), ("Toaster", 0.28, 0.2, 0.18), ("CoffeeMachine", 0.25, 0.35, 0.3),
               ("Kettle", 0.2, 0.25, 0.2), ("Bowl", 0.22, 0.08, 0.22)]
    for k, (cls, gw, gh, gd) in enumerate(gadgets):
        if slots and rng.random() < 0.7:
            u = slots.pop()
            it.add(cls, u - gw / 2, 0.9, 0.08, u + gw / 2, 0.9 + gh, 0.08 + gd, obj=5 + k)
            if cls == "Microwave":
                it.add(cls, u - gw / 2 + 0.04, 0.94, 0.08 + gd, u + gw / 5, 0.9 + gh - 0.04, 0.09 + gd,
                       obj=5 + k, shade=2.5)
    return it.finish()


def upper_cabinets(w) -> Item:
    it = Item("upper", w, 0.35)
    return cabinet_body(it, "Cabinet", w, 0.7, 0.35, max(1, int(round(w / 0.5))), y0=1.5).finish()


def fridge(rng) -> Item:
    h = rng.uniform(1.75, 1.95)
    it = Item("Fridge", 0.8, 0.75).add("Fridge", -0.4, 0, 0, 0.4, h, 0.72)
    it.add("Fridge", -0.38, h * 0.62, 0.72, 0.38, h - 0.02, 0.74, shade=0.97)
    it.add("Fridge", -0.38, 0.05, 0.72, 0.38, h * 0.62 - 0.02, 0.74, shade=0.97)
    for y0, y1 in ((h * 0.66, h * 0.85), (h * 0.35, h * 0.57)):
        it.add("Fridge", 0.28, y0, 0.74, 0.31, y1, 0.77, shade=0.5)
    return it.finish()


def garbage_can() -> Item:
    it = Item("GarbageCan", 0.32, 0.32).add("GarbageCan", -0.15, 0, 0.02, 0.15, 0.45, 0.3)
    return it.add("GarbageCan", -0.16, 0.45, 0.01, 0.16, 0.48, 0.31, shade=0.7).finish()


def toilet() -> Item:
    it = Item("Toilet", 0.42, 0.68).add("Toilet", -0.2, 0, 0.0, 0.2, 0.8, 0.2)  # tank
    it.add("Toilet", -0.14, 0, 0.2, 0.14, 0.38, 0.6)  # bowl
    it.add("Toilet", -0.19, 0.38, 0.18, 0.19, 0.42, 0.68, shade=0.93)  # seat
    it.add("ToiletPaper", 0.3, 0.6, 0.0, 0.42, 0.72, 0.12, obj=1)
    return it.finish()


def vanity(rng, w) -> Item:
    it = cabinet_body(Item("vanity", w, 0.5), "Cabinet", w, 0.8, 0.5, 2)
    it.add("Sink", -0.25, 0.8, 0.08, 0.25, 0.9, 0.45, obj=1)
    it.add("Sink", -0.2, 0.895, 0.13, 0.2, 0.905, 0.4, obj=1, shade=0.7)
    it.add("Sink", -0.02, 0.9, 0.02, 0.02, 1.1, 0.06, obj=1, shade=1.1)
    it.add("SoapBottle", 0.3, 0.8, 0.1, 0.37, 0.98, 0.17, obj=2)
    return it.finish()


def bathtub(rng, w=1.6, d=0.75) -> Item:
    it = Item("Bathtub", w, d).add("Bathtub", -w / 2, 0, 0, w / 2, 0.15, d)
    t = 0.08
    sides = ((-w / 2, 0, w / 2, t), (-w / 2, d - t, w / 2, d), (-w / 2, 0, -w / 2 + t, d), (w / 2 - t, 0, w / 2, d))
    for u0, v0, u1, v1 in sides:
        it.add("Bathtub", u0, 0.15, v0, u1, 0.58, v1)
    cw = w * rng.uniform(0.4, 0.7)
    it.add("ShowerCurtain", -w / 2, 0.65, d - 0.02, -w / 2 + cw, 2.0, d, obj=1)
    return it.finish()


def towel(rng) -> Item:
    color = tuple(rng.uniform(0.2, 0.9, 3))
    it = Item("Towel", 0.6, 0.1).add("Towel", -0.3, 1.0, 0.0, 0.3, 1.05, 0.06, shade=0.5, color=(0.7, 0.7, 0.72))
    return it.add("Towel", -0.25, 0.5, 0.02, 0.25, 1.05, 0.07, color=color).finish()
