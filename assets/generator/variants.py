"""The catalog table: every object variant, its words, its physical figures and its builder.

The first 26 rows are the version-1 catalog (the shipped grounding model was trained on them):
their ids, names, shapes, sizes and colour words do not change.  Splits (``SPLITS``): ``seen``
objects are the training objects; a ``novel-instance`` is an unseen colour, size or print of a
seen name; a ``novel-class`` has a name (and nouns) that no seen object and no category uses.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from assets.generator import models as m
from assets.generator.models import PALETTE, Model, shade
from assets.generator.textures import Band, Label, Skin

CATEGORY_NOUNS: dict[str, tuple[str, ...]] = {
    "fruit": ("fruit",),
    "soda can": ("soda can", "can", "soda", "soda pop can", "drink can"),
    "food container": ("food container", "container", "food box", "lunch box", "plastic container"),
    "spray bottle": ("spray bottle", "bottle", "sprayer", "spray"),
    "hardware": ("hardware", "device", "gadget"),
}


@dataclass(frozen=True)
class Variant:
    variant: str
    name: str
    category: str
    color: str
    shape: str
    mass_kg: float
    friction: float
    nouns: tuple[str, ...]
    build: Callable[[], Model]
    upright: bool = True
    split: str = "seen"

    @property
    def category_nouns(self) -> tuple[str, ...]:
        return CATEGORY_NOUNS[self.category]


P = PALETTE
SEEN, INSTANCE, CLASS = "seen", "novel-instance", "novel-class"


# ---------------------------------------------------------------- surfaces shared by many rows


def fruit_skin(color: str, blush: str | None = None, blush_amount: float = 0.35, speckles: int = 80,
               stripes: float = 0.0, mottle: float = 0.08, speckle_shade: float = 1.25) -> Skin:  # fmt: skip
    return Skin(
        base=P[color][:3], mottle=mottle, blush=None if blush is None else P[blush][:3], blush_amount=blush_amount,
        speckle=shade(color, speckle_shade)[:3], speckles=speckles, stripes=stripes,
    )  # fmt: skip


def apple_skin(color: str, blush: str) -> Skin:
    return fruit_skin(color, blush, 0.3, speckles=90, stripes=0.12)


def citrus_skin(color: str) -> Skin:
    return fruit_skin(color, speckles=500, mottle=0.05, speckle_shade=0.85)


def can_label(body: str, band: str, text: str, text_color: str = "white") -> Label:
    """A can's print: body colour, a band round its upper half, the brand word below it."""
    return Label(P[body][:3], text, P[text_color][:3], (Band(0.62, 0.18, P[band][:3]),), text_height=0.24,
                 text_center=0.32)  # fmt: skip


def lid_label(color: str, text: str, factor: float = 0.85, text_color: str = "white") -> Label:
    """A lid or foil printed with the brand word once (the top view shows it)."""
    return Label(shade(color, factor)[:3], text, P[text_color][:3], repeats=1, text_height=0.22, size=(128, 128))


def bottle_label(color: str, text: str, panel: str, text_color: str = "black") -> Label:
    """A bottle's sticker: the word on a small panel, the bottle's own colour around it."""
    return Label(P[color][:3], text, P[text_color][:3], text_height=0.1, text_center=0.35, panel=P[panel][:3])


def box_label(color: str, text: str, text_color: str = "white", band: str | None = None, height: float = 0.22) -> Label:
    bands = () if band is None else (Band(0.2, 0.14, P[band][:3]),)
    return Label(P[color][:3], text, P[text_color][:3], bands, repeats=1, text_height=height, size=(128, 128))


def device_label(color: str, text: str) -> Label:
    """Small grey print on a device's casing (a rating, a model number)."""
    return box_label(color, text, "gray", height=0.1)


def container(variant: str, color: str, length: float, height: float, split: str = SEEN, text: str = "FRESH",
              mass: float = 0.18, width: float = 7.6) -> Variant:  # fmt: skip
    """A rectangular version-1 style food container with a printed lid."""
    lid = lid_label(color, text)
    return Variant(variant, "food container", "food container", color, "rectangular", mass, 0.6, ("food container",),
                   lambda: m.rectangular_container(color, width, length, height, lid), split=split)  # fmt: skip


def round_tub(variant: str, color: str, diameter: float, height: float, split: str = SEEN, text: str = "DELI",
              mass: float = 0.12) -> Variant:  # fmt: skip
    """A round version-1 style food container with a printed lid."""
    lid = lid_label(color, text)
    return Variant(variant, "food container", "food container", color, "round", mass, 0.6, ("food container",),
                   lambda: m.round_container(color, diameter, height, lid), split=split)  # fmt: skip


SPRAY_NOUNS = ("spray bottle", "sprayer")
CHARGER_NOUNS = ("charger adapter", "charger", "adapter", "plug")
CAN = "cylindrical"

VARIANTS: tuple[Variant, ...] = (
    # -------------------------------------------------------- version 1 (seen)
    Variant("apple_red_large", "apple", "fruit", "red", "round", 0.20, 0.7, ("apple",), lambda: m.apple(apple_skin("apple red", "yellow"), 1.0)),
    Variant("apple_red_small", "apple", "fruit", "red", "round", 0.11, 0.7, ("apple",), lambda: m.apple(apple_skin("apple red", "yellow"), 0.8)),
    Variant("apple_green", "apple", "fruit", "green", "round", 0.17, 0.7, ("apple",), lambda: m.apple(apple_skin("apple green", "yellow"), 0.93)),
    Variant("orange", "orange", "fruit", "orange", "round", 0.18, 0.8, ("orange",), lambda: m.round_fruit(citrus_skin("orange"), 3.6, 3.4)),
    Variant("lemon", "lemon", "fruit", "yellow", "oval", 0.10, 0.8, ("lemon",), lambda: m.oval_fruit(citrus_skin("yellow"), 3.0, 2.3, 0.45)),
    Variant("banana", "banana", "fruit", "yellow", "curved", 0.12, 0.7, ("banana",), lambda: m.banana(fruit_skin("yellow", "lime green", 0.25, 160, speckle_shade=0.3)), upright=False),
    Variant("coke_can", "coke can", "soda can", "red", CAN, 0.35, 0.5, ("coke can", "coke", "coca cola", "coca-cola can"), lambda: m.soda_can(can_label("red", "white", "Coca-Cola"), 6.6, 12.2)),
    Variant("pepsi_can", "pepsi can", "soda can", "blue", CAN, 0.35, 0.5, ("pepsi can", "pepsi"), lambda: m.soda_can(can_label("blue", "red", "PEPSI"), 6.6, 12.2)),
    Variant("sprite_can", "sprite can", "soda can", "green", CAN, 0.35, 0.5, ("sprite can", "sprite"), lambda: m.soda_can(can_label("green", "yellow", "SPRITE"), 6.6, 12.2)),
    Variant("fanta_can", "fanta can", "soda can", "orange", CAN, 0.35, 0.5, ("fanta can", "fanta"), lambda: m.soda_can(can_label("orange", "blue", "FANTA"), 6.6, 12.2)),
    Variant("red_bull_can", "red bull can", "soda can", "silver", CAN, 0.27, 0.5, ("red bull can", "red bull", "energy drink"), lambda: m.soda_can(can_label("silver", "blue", "Red Bull", "red"), 5.3, 13.5)),
    container("container_blue_long", "blue", 15.0, 6.0, mass=0.22),
    container("container_blue_short", "blue", 11.0, 6.0, mass=0.16),
    container("container_red", "red", 12.5, 5.0),
    round_tub("container_green_round", "green", 7.4, 7.0, mass=0.15),
    round_tub("container_white_round", "white", 6.2, 5.0, mass=0.10),
    Variant("spray_bottle_white", "spray bottle", "spray bottle", "white", CAN, 0.45, 0.6, SPRAY_NOUNS, lambda: m.trigger_sprayer(bottle_label("white", "GLASS", "light blue"), "dark gray")),
    Variant("spray_bottle_black", "spray bottle", "spray bottle", "black", CAN, 0.45, 0.6, SPRAY_NOUNS, lambda: m.trigger_sprayer(bottle_label("black", "CLEAN", "yellow"), "gray")),
    Variant("spray_bottle_blue", "spray bottle", "spray bottle", "blue", CAN, 0.45, 0.6, SPRAY_NOUNS, lambda: m.trigger_sprayer(bottle_label("blue", "WINDOW", "white"), "white")),
    Variant("spray_bottle_green", "spray bottle", "spray bottle", "green", CAN, 0.35, 0.6, SPRAY_NOUNS, lambda: m.trigger_sprayer(bottle_label("green", "ECO", "white"), "white", 5.3, 11.0)),
    Variant("charger_white_large", "charger adapter", "hardware", "white", "square", 0.09, 0.7, CHARGER_NOUNS, lambda: m.charger_adapter(device_label("white", "5V 2A"), 4.4, 4.4, 3.4)),
    Variant("charger_white_small", "charger adapter", "hardware", "white", "square", 0.05, 0.7, CHARGER_NOUNS, lambda: m.charger_adapter(device_label("white", "5V 1A"), 3.4, 3.4, 2.6)),
    Variant("charger_black", "charger adapter", "hardware", "black", "rectangular", 0.15, 0.7, CHARGER_NOUNS, lambda: m.charger_adapter(device_label("black", "65W USB-C"), 4.2, 6.4, 3.0)),
    Variant("power_bank_blue", "power bank", "hardware", "blue", "rectangular", 0.20, 0.7, ("power bank", "battery pack", "battery"), lambda: m.power_bank(box_label("blue", "10000mAh", height=0.14))),
    Variant("tape_roll_gray", "tape roll", "hardware", "gray", "round", 0.10, 0.9, ("tape roll", "tape", "roll of tape", "duct tape"), lambda: m.tape_roll(fruit_skin("gray", speckles=0, mottle=0.06))),
    Variant("mouse_black", "computer mouse", "hardware", "black", "oval", 0.09, 0.7, ("computer mouse", "mouse"), lambda: m.computer_mouse(device_label("black", "logo"))),
    # -------------------------------------------------------- fruit
    Variant("pear_green", "pear", "fruit", "green", "pear-shaped", 0.18, 0.7, ("pear",), lambda: m.pear(fruit_skin("apple green", "yellow", 0.3, 200, speckle_shade=0.6), 1.0)),
    Variant("pear_green_small", "pear", "fruit", "green", "pear-shaped", 0.11, 0.7, ("pear",), lambda: m.pear(fruit_skin("apple green", "yellow", 0.3, 150, speckle_shade=0.6), 0.8)),
    Variant("peach", "peach", "fruit", "orange", "round", 0.15, 0.7, ("peach",), lambda: m.round_fruit(fruit_skin("orange", "red", 0.45, 0, mottle=0.1), 3.3, 3.2, top_color="brown")),
    Variant("plum", "plum", "fruit", "purple", "round", 0.07, 0.7, ("plum",), lambda: m.round_fruit(fruit_skin("purple", "dark red", 0.3, 60), 2.5, 2.8, top_color="brown", finish=m.GLOSSY)),
    Variant("lime", "lime", "fruit", "green", "oval", 0.07, 0.8, ("lime",), lambda: m.oval_fruit(citrus_skin("green"), 2.4, 2.2, 0.2)),
    Variant("apple_yellow", "apple", "fruit", "yellow", "round", 0.17, 0.7, ("apple",), lambda: m.apple(apple_skin("yellow", "orange"), 0.9), split=INSTANCE),
    Variant("orange_small", "orange", "fruit", "orange", "round", 0.10, 0.8, ("orange",), lambda: m.round_fruit(citrus_skin("orange"), 2.9, 2.6), split=INSTANCE),
    Variant("banana_green", "banana", "fruit", "green", "curved", 0.12, 0.7, ("banana",), lambda: m.banana(fruit_skin("lime green", "yellow", 0.2, 20, speckle_shade=0.5)), upright=False, split=INSTANCE),
    Variant("pear_yellow", "pear", "fruit", "yellow", "pear-shaped", 0.16, 0.7, ("pear",), lambda: m.pear(fruit_skin("yellow", "orange", 0.25, 200, speckle_shade=0.6), 0.92), split=INSTANCE),
    Variant("plum_red", "plum", "fruit", "red", "round", 0.08, 0.7, ("plum",), lambda: m.round_fruit(fruit_skin("dark red", "purple", 0.3, 60), 2.6, 2.9, top_color="brown", finish=m.GLOSSY), split=INSTANCE),
    Variant("kiwi", "kiwi", "fruit", "brown", "oval", 0.08, 0.9, ("kiwi", "kiwi fruit", "kiwifruit"), lambda: m.oval_fruit(fruit_skin("brown", speckles=900, mottle=0.12, speckle_shade=0.6), 3.2, 2.5, 0.0), split=CLASS),
    Variant("kiwi_small", "kiwi", "fruit", "brown", "oval", 0.06, 0.9, ("kiwi", "kiwi fruit", "kiwifruit"), lambda: m.oval_fruit(fruit_skin("brown", speckles=700, mottle=0.12, speckle_shade=0.6), 2.6, 2.1, 0.0), split=CLASS),
    Variant("mango", "mango", "fruit", "yellow", "oval", 0.30, 0.8, ("mango",), lambda: m.oval_fruit(fruit_skin("yellow", "red", 0.4, 120, speckle_shade=0.8), 5.2, 3.4, 0.1, squash=0.8), split=CLASS),
    Variant("mango_green", "mango", "fruit", "green", "oval", 0.28, 0.8, ("mango",), lambda: m.oval_fruit(fruit_skin("green", "yellow", 0.3, 120, speckle_shade=1.4), 5.0, 3.3, 0.1, squash=0.8), split=CLASS),
    Variant("avocado", "avocado", "fruit", "green", "pear-shaped", 0.20, 0.8, ("avocado",), lambda: m.pear(fruit_skin("dark green", speckles=900, mottle=0.15, speckle_shade=1.8), 0.85, neck=2.2), split=CLASS),
    Variant("pomegranate", "pomegranate", "fruit", "red", "round", 0.28, 0.8, ("pomegranate",), lambda: m.round_fruit(fruit_skin("red", "dark red", 0.4, 60), 3.4, 3.2, top="crown", top_color="dark red"), split=CLASS),
    Variant("tomato", "tomato", "fruit", "red", "round", 0.12, 0.7, ("tomato",), lambda: m.round_fruit(fruit_skin("red", "orange", 0.2, 0, mottle=0.05), 3.3, 2.6, finish=m.GLOSSY), split=CLASS),
    # -------------------------------------------------------- soda cans
    Variant("coke_can_mini", "coke can", "soda can", "red", CAN, 0.24, 0.5, ("coke can", "coke", "coca cola", "coca-cola can"), lambda: m.soda_can(can_label("red", "white", "Coca-Cola"), 5.8, 9.2)),
    Variant("seven_up_can", "7up can", "soda can", "green", CAN, 0.35, 0.5, ("7up can", "7up", "seven up"), lambda: m.soda_can(can_label("green", "white", "7UP", "red"), 6.6, 12.2)),
    Variant("dr_pepper_can", "dr pepper can", "soda can", "red", CAN, 0.35, 0.5, ("dr pepper can", "dr pepper"), lambda: m.soda_can(can_label("dark red", "white", "Dr Pepper"), 6.6, 12.2)),
    Variant("pepsi_can_mini", "pepsi can", "soda can", "blue", CAN, 0.24, 0.5, ("pepsi can", "pepsi"), lambda: m.soda_can(can_label("blue", "red", "PEPSI"), 5.8, 9.2)),
    Variant("coke_can_black", "coke can", "soda can", "black", CAN, 0.35, 0.5, ("coke can", "coke", "coke zero", "coca-cola can"), lambda: m.soda_can(can_label("black", "red", "Coca-Cola", "red"), 6.6, 12.2), split=INSTANCE),
    Variant("fanta_can_purple", "fanta can", "soda can", "purple", CAN, 0.35, 0.5, ("fanta can", "fanta"), lambda: m.soda_can(can_label("purple", "green", "FANTA"), 6.6, 12.2), split=INSTANCE),
    Variant("sprite_can_tall", "sprite can", "soda can", "green", CAN, 0.50, 0.5, ("sprite can", "sprite"), lambda: m.soda_can(can_label("green", "yellow", "SPRITE"), 6.6, 15.7), split=INSTANCE),
    Variant("red_bull_can_blue", "red bull can", "soda can", "blue", CAN, 0.27, 0.5, ("red bull can", "red bull", "energy drink"), lambda: m.soda_can(can_label("blue", "silver", "Red Bull", "red"), 5.3, 13.5), split=INSTANCE),
    Variant("pepsi_can_silver", "pepsi can", "soda can", "silver", CAN, 0.35, 0.5, ("pepsi can", "pepsi", "diet pepsi"), lambda: m.soda_can(can_label("silver", "blue", "PEPSI", "blue"), 6.6, 12.2), split=INSTANCE),
    Variant("monster_can_black", "monster can", "soda can", "black", CAN, 0.50, 0.5, ("monster can", "monster"), lambda: m.soda_can(can_label("black", "lime green", "MONSTER", "lime green"), 6.6, 16.8), split=CLASS),
    Variant("monster_can_white", "monster can", "soda can", "white", CAN, 0.50, 0.5, ("monster can", "monster"), lambda: m.soda_can(can_label("white", "silver", "MONSTER", "black"), 6.6, 16.8), split=CLASS),
    Variant("mountain_dew_can", "mountain dew can", "soda can", "green", CAN, 0.35, 0.5, ("mountain dew can", "mountain dew"), lambda: m.soda_can(can_label("lime green", "red", "DEW", "black"), 6.6, 12.2), split=CLASS),
    Variant("root_beer_can", "root beer can", "soda can", "brown", CAN, 0.35, 0.5, ("root beer can", "root beer"), lambda: m.soda_can(can_label("brown", "orange", "ROOT BEER", "beige"), 6.6, 12.2), split=CLASS),
    Variant("iced_tea_can", "iced tea can", "soda can", "yellow", CAN, 0.50, 0.5, ("iced tea can", "iced tea"), lambda: m.soda_can(can_label("yellow", "green", "ICED TEA", "dark green"), 6.6, 16.8), split=CLASS),
    # -------------------------------------------------------- food containers
    Variant("yogurt_cup_white", "yogurt cup", "food container", "white", "round", 0.17, 0.6, ("yogurt cup", "yogurt", "yoghurt"), lambda: m.cup(bottle_label("white", "YOGURT", "light blue", "blue"), lid_label("white", "YOGURT", 0.95, "blue"), 6.8, 7.0)),
    Variant("yogurt_cup_white_small", "yogurt cup", "food container", "white", "round", 0.12, 0.6, ("yogurt cup", "yogurt", "yoghurt"), lambda: m.cup(bottle_label("white", "YOGURT", "light blue", "blue"), lid_label("white", "YOGURT", 0.95, "blue"), 5.6, 5.4)),
    Variant("jam_jar_red", "jam jar", "food container", "red", "cylindrical", 0.40, 0.6, ("jam jar", "jar of jam", "jam"), lambda: m.jar(bottle_label("dark red", "JAM", "beige"), lid_label("red", "JAM", 1.0), 6.8, 9.0)),
    Variant("spice_jar_brown", "spice jar", "food container", "brown", "cylindrical", 0.12, 0.6, ("spice jar", "spice"), lambda: m.jar(bottle_label("brown", "CINNAMON", "white"), lid_label("brown", "SPICE", 1.0), 4.6, 10.0)),
    Variant("jam_jar_red_small", "jam jar", "food container", "red", "cylindrical", 0.25, 0.6, ("jam jar", "jar of jam", "jam"), lambda: m.jar(bottle_label("dark red", "JAM", "beige"), lid_label("red", "JAM", 1.0), 5.6, 7.0)),
    container("container_yellow", "yellow", 13.0, 5.5, INSTANCE, "SNACK", width=7.0),
    round_tub("container_black_round", "black", 6.8, 6.0, INSTANCE, "SOUP"),
    Variant("yogurt_cup_pink", "yogurt cup", "food container", "pink", "round", 0.17, 0.6, ("yogurt cup", "yogurt", "yoghurt"), lambda: m.cup(bottle_label("pink", "BERRY", "white", "red"), lid_label("pink", "BERRY", 1.0, "red"), 6.8, 7.0), split=INSTANCE),
    Variant("jam_jar_purple", "jam jar", "food container", "purple", "cylindrical", 0.40, 0.6, ("jam jar", "jar of jam", "jam"), lambda: m.jar(bottle_label("purple", "GRAPE", "beige"), lid_label("purple", "GRAPE", 1.0), 6.8, 9.0), split=INSTANCE),
    Variant("spice_jar_red", "spice jar", "food container", "red", "cylindrical", 0.12, 0.6, ("spice jar", "spice"), lambda: m.jar(bottle_label("red", "PAPRIKA", "white"), lid_label("red", "SPICE", 0.8), 4.6, 10.0), split=INSTANCE),
    Variant("milk_carton_white", "milk carton", "food container", "white", "rectangular", 0.30, 0.6, ("milk carton", "milk"), lambda: m.carton(box_label("white", "MILK", "blue", "blue"), 6.4, 6.4, 12.0, gable=True), split=CLASS),
    Variant("milk_carton_brown", "milk carton", "food container", "brown", "rectangular", 0.30, 0.6, ("milk carton", "milk", "chocolate milk"), lambda: m.carton(box_label("brown", "CHOCO", "white", "beige"), 6.4, 6.4, 12.0, gable=True), split=CLASS),
    Variant("juice_box_orange", "juice box", "food container", "orange", "rectangular", 0.22, 0.6, ("juice box", "juice"), lambda: m.carton(box_label("orange", "JUICE", "white", "green"), 6.3, 4.0, 10.5, gable=False), split=CLASS),
    Variant("juice_box_green", "juice box", "food container", "green", "rectangular", 0.22, 0.6, ("juice box", "juice"), lambda: m.carton(box_label("green", "APPLE", "white", "red"), 6.3, 4.0, 10.5, gable=False), split=CLASS),
    Variant("takeout_box_white", "takeout box", "food container", "white", "rectangular", 0.15, 0.6, ("takeout box", "takeout", "noodle box"), lambda: m.takeout_box(box_label("white", "THANK YOU", "red", "red", 0.14), 6.5, 10.0, 8.5), split=CLASS),
    # -------------------------------------------------------- spray bottles
    Variant("plant_mister_green", "plant mister", "spray bottle", "green", CAN, 0.25, 0.6, ("plant mister", "mister", "water sprayer"), lambda: m.trigger_sprayer(bottle_label("dark green", "MIST", "white"), "white", 6.0, 9.0)),
    Variant("pump_bottle_white", "pump bottle", "spray bottle", "white", CAN, 0.40, 0.6, ("pump bottle", "soap dispenser", "soap pump"), lambda: m.pump_bottle(bottle_label("white", "SOAP", "pink"), "white", 6.2, 14.0)),
    Variant("pump_bottle_white_small", "pump bottle", "spray bottle", "white", CAN, 0.25, 0.6, ("pump bottle", "soap dispenser", "soap pump"), lambda: m.pump_bottle(bottle_label("white", "SOAP", "pink"), "white", 5.0, 10.0)),
    Variant("hairspray_silver", "hairspray", "spray bottle", "silver", CAN, 0.30, 0.5, ("hairspray", "hair spray", "hairspray can"), lambda: m.aerosol_can(bottle_label("silver", "HAIR", "pink"), "silver", 5.3, 20.0)),
    Variant("spray_bottle_white_small", "spray bottle", "spray bottle", "white", CAN, 0.35, 0.6, SPRAY_NOUNS, lambda: m.trigger_sprayer(bottle_label("white", "GLASS", "light blue"), "dark gray", 5.3, 11.0)),
    Variant("spray_bottle_yellow", "spray bottle", "spray bottle", "yellow", CAN, 0.45, 0.6, SPRAY_NOUNS, lambda: m.trigger_sprayer(bottle_label("yellow", "LEMON", "white"), "white"), split=INSTANCE),
    Variant("spray_bottle_red", "spray bottle", "spray bottle", "red", CAN, 0.35, 0.6, SPRAY_NOUNS, lambda: m.trigger_sprayer(bottle_label("red", "OVEN", "white"), "black", 5.3, 11.0), split=INSTANCE),
    Variant("plant_mister_blue", "plant mister", "spray bottle", "blue", CAN, 0.25, 0.6, ("plant mister", "mister", "water sprayer"), lambda: m.trigger_sprayer(bottle_label("light blue", "MIST", "white"), "blue", 6.0, 9.0), split=INSTANCE),
    Variant("pump_bottle_pink", "pump bottle", "spray bottle", "pink", CAN, 0.40, 0.6, ("pump bottle", "soap dispenser", "soap pump"), lambda: m.pump_bottle(bottle_label("pink", "SOAP", "white"), "white", 6.2, 14.0), split=INSTANCE),
    Variant("hairspray_black", "hairspray", "spray bottle", "black", CAN, 0.30, 0.5, ("hairspray", "hair spray", "hairspray can"), lambda: m.aerosol_can(bottle_label("black", "HOLD", "gold", "white"), "black", 5.3, 20.0), split=INSTANCE),
    Variant("air_freshener_purple", "air freshener", "spray bottle", "purple", CAN, 0.30, 0.5, ("air freshener", "room spray"), lambda: m.aerosol_can(bottle_label("purple", "LAVENDER", "white"), "purple", 5.3, 19.0), split=CLASS),
    Variant("air_freshener_blue", "air freshener", "spray bottle", "blue", CAN, 0.30, 0.5, ("air freshener", "room spray"), lambda: m.aerosol_can(bottle_label("blue", "OCEAN", "white"), "white", 5.3, 19.0), split=CLASS),
    Variant("perfume_bottle_pink", "perfume bottle", "spray bottle", "pink", "rectangular", 0.20, 0.5, ("perfume bottle", "perfume"), lambda: m.perfume_bottle(box_label("pink", "PARFUM", "gold", height=0.14), "gold", 6.0, 3.4, 10.5), split=CLASS),
    Variant("hand_sanitizer_blue", "hand sanitizer", "spray bottle", "blue", CAN, 0.30, 0.6, ("hand sanitizer", "sanitizer"), lambda: m.pump_bottle(bottle_label("light blue", "CLEAN HANDS", "white", "blue"), "blue", 5.4, 12.0), split=CLASS),
    # -------------------------------------------------------- hardware
    Variant("screwdriver_red", "screwdriver", "hardware", "red", "long", 0.12, 0.7, ("screwdriver",), lambda: m.screwdriver(box_label("red", "PH2", "black", "black", 0.3), 22.0, 1.6), upright=False),
    Variant("screwdriver_yellow", "screwdriver", "hardware", "yellow", "long", 0.08, 0.7, ("screwdriver",), lambda: m.screwdriver(box_label("yellow", "SL4", "black", "black", 0.3), 16.0, 1.4), upright=False),
    Variant("remote_control_black", "remote control", "hardware", "black", "rectangular", 0.12, 0.8, ("remote control", "remote", "tv remote"), lambda: m.remote_control(box_label("black", "1 2 3", "gray", "dark gray", 0.18), 17.0, 4.8, 2.6)),
    Variant("screwdriver_red_small", "screwdriver", "hardware", "red", "long", 0.07, 0.7, ("screwdriver",), lambda: m.screwdriver(box_label("red", "PH1", "black", "black", 0.3), 15.0, 1.4), upright=False),
    Variant("power_bank_black", "power bank", "hardware", "black", "rectangular", 0.20, 0.7, ("power bank", "battery pack", "battery"), lambda: m.power_bank(box_label("black", "20000mAh", "silver", height=0.14)), split=INSTANCE),
    Variant("mouse_white", "computer mouse", "hardware", "white", "oval", 0.09, 0.7, ("computer mouse", "mouse"), lambda: m.computer_mouse(device_label("white", "logo")), split=INSTANCE),
    Variant("tape_roll_blue", "tape roll", "hardware", "blue", "round", 0.10, 0.9, ("tape roll", "tape", "roll of tape", "painter's tape"), lambda: m.tape_roll(fruit_skin("blue", speckles=0, mottle=0.06)), split=INSTANCE),
    Variant("charger_blue", "charger adapter", "hardware", "blue", "rectangular", 0.12, 0.7, CHARGER_NOUNS, lambda: m.charger_adapter(device_label("blue", "30W"), 4.0, 5.6, 3.0), split=INSTANCE),
    Variant("screwdriver_blue", "screwdriver", "hardware", "blue", "long", 0.12, 0.7, ("screwdriver",), lambda: m.screwdriver(box_label("blue", "T20", "yellow", "yellow", 0.3), 20.0, 1.5), upright=False, split=INSTANCE),
    Variant("remote_control_white", "remote control", "hardware", "white", "rectangular", 0.10, 0.8, ("remote control", "remote", "tv remote"), lambda: m.remote_control(box_label("white", "1 2 3", "gray", "silver", 0.18), 15.0, 4.4, 2.6), split=INSTANCE),
    Variant("stapler_black", "stapler", "hardware", "black", "long", 0.30, 0.7, ("stapler",), lambda: m.stapler(device_label("black", "OFFICE"), 14.0, 4.0), split=CLASS),
    Variant("stapler_red", "stapler", "hardware", "red", "long", 0.25, 0.7, ("stapler",), lambda: m.stapler(device_label("red", "MINI"), 12.0, 3.6), split=CLASS),
    Variant("multimeter", "multimeter", "hardware", "yellow", "rectangular", 0.35, 0.8, ("multimeter", "voltmeter", "meter"), lambda: m.multimeter(Label(P["yellow"][:3], "188.8", (0.6, 0.8, 0.5), repeats=1, text_height=0.1, text_center=0.75, panel=P["dark gray"][:3], size=(128, 128)), 13.0, 6.8, 3.4), split=CLASS),
    Variant("glue_stick_purple", "glue stick", "hardware", "purple", CAN, 0.04, 0.7, ("glue stick", "glue"), lambda: m.glue_stick(bottle_label("purple", "GLUE", "white"), shade("purple", 0.6), 2.8, 10.0), split=CLASS),
    Variant("glue_stick_white", "glue stick", "hardware", "white", CAN, 0.03, 0.7, ("glue stick", "glue"), lambda: m.glue_stick(bottle_label("white", "GLUE", "red", "white"), shade("red", 1.0), 2.4, 8.5), split=CLASS),
)  # fmt: skip
