"""Index tables of the world: room types, furniture kinds and semantic class ids.

Every other table is derived from the ones written here, never written twice.
"""

from __future__ import annotations

from dataclasses import dataclass

ROOM_TYPES: tuple[str, ...] = (
    "bedroom",
    "kids_bedroom",
    "kitchen",
    "bathroom",
    "living_room",
    "dining_room",
    "study",
    "gym",
    "hallway",
    "laundry",
    "storage",
)


@dataclass(frozen=True)
class FurnitureKind:
    """A furniture class: its default footprint (width x depth, metres), height and where it goes."""

    name: str
    width: float
    depth: float
    height: float
    rooms: tuple[str, ...]
    against_wall: bool = True


FURNITURE: tuple[FurnitureKind, ...] = (
    FurnitureKind("couch", 2.0, 0.9, 0.8, ("living_room",)),
    FurnitureKind("tv", 1.2, 0.4, 1.3, ("living_room", "kids_bedroom")),
    FurnitureKind("dining_table", 1.8, 0.9, 0.75, ("dining_room", "kitchen"), against_wall=False),
    FurnitureKind("chair", 0.5, 0.5, 0.9, ("dining_room", "study", "kitchen")),
    FurnitureKind("plant", 0.5, 0.5, 1.2, ("hallway", "living_room", "dining_room", "study")),
    FurnitureKind("bed", 1.6, 2.0, 0.6, ("bedroom", "kids_bedroom")),
    FurnitureKind("toilet", 0.5, 0.7, 0.8, ("bathroom",)),
    FurnitureKind("bathtub", 1.7, 0.8, 0.6, ("bathroom",)),
    FurnitureKind("sink", 0.6, 0.5, 0.9, ("bathroom", "laundry")),
    FurnitureKind("fridge", 0.8, 0.7, 1.9, ("kitchen",)),
    FurnitureKind("stove", 0.7, 0.7, 0.9, ("kitchen",)),
    FurnitureKind("kitchen_counter", 1.8, 0.6, 0.9, ("kitchen",)),
    FurnitureKind("desk", 1.4, 0.7, 0.75, ("study", "kids_bedroom")),
    FurnitureKind("wardrobe", 1.2, 0.6, 2.0, ("bedroom", "kids_bedroom")),
    FurnitureKind("bookshelf", 1.0, 0.4, 1.9, ("study", "living_room")),
    FurnitureKind("treadmill", 0.8, 1.8, 1.3, ("gym",)),
    FurnitureKind("exercise_bike", 0.6, 1.2, 1.1, ("gym",)),
    FurnitureKind("lamp", 0.4, 0.4, 1.6, ("living_room", "bedroom", "study")),
    FurnitureKind("armchair", 0.9, 0.9, 0.9, ("living_room", "study")),
    FurnitureKind("coffee_table", 1.0, 0.6, 0.45, ("living_room",), against_wall=False),
    FurnitureKind("washing_machine", 0.6, 0.6, 0.85, ("laundry", "bathroom")),
    FurnitureKind("cabinet", 1.0, 0.5, 1.1, ("storage", "laundry", "hallway", "dining_room")),
    FurnitureKind("nightstand", 0.5, 0.4, 0.55, ("bedroom",)),
    FurnitureKind("toy_box", 0.8, 0.5, 0.5, ("kids_bedroom",)),
)
FURNITURE_BY_NAME: dict[str, FurnitureKind] = {kind.name: kind for kind in FURNITURE}

STRUCTURE_CLASSES: tuple[str, ...] = ("floor", "ceiling", "wall", "door_frame")
SEMANTIC_CLASSES: tuple[str, ...] = (*STRUCTURE_CLASSES, *(kind.name for kind in FURNITURE), "robot")
CLASS_ID: dict[str, int] = {name: index for index, name in enumerate(SEMANTIC_CLASSES)}
NUM_CLASSES: int = len(SEMANTIC_CLASSES)
FLOOR, CEILING, WALL, DOOR_FRAME = (CLASS_ID[name] for name in STRUCTURE_CLASSES)
ROBOT: int = CLASS_ID["robot"]

# Geometry of the world, metres.
CEILING_HEIGHT = 2.5
DOOR_HEIGHT = 2.1
ROBOT_HEIGHT = 0.8
ROBOT_RADIUS = 0.3

# Colours (RGB) for pictures; one per semantic class, then one per room type. Chosen to be
# distinguishable, not meaningful.
CLASS_COLORS: tuple[tuple[int, int, int], ...] = (
    (200, 200, 200),  # floor
    (245, 245, 245),  # ceiling
    (90, 90, 110),  # wall
    (140, 80, 30),  # door_frame
    (40, 160, 60),  # couch
    (20, 20, 20),  # tv
    (230, 200, 40),  # dining_table
    (170, 120, 60),  # chair
    (20, 110, 30),  # plant
    (80, 120, 200),  # bed
    (250, 250, 255),  # toilet
    (150, 220, 240),  # bathtub
    (120, 200, 220),  # sink
    (210, 210, 230),  # fridge
    (60, 60, 60),  # stove
    (160, 140, 120),  # kitchen_counter
    (130, 90, 50),  # desk
    (100, 60, 40),  # wardrobe
    (150, 70, 70),  # bookshelf
    (200, 60, 160),  # treadmill
    (180, 80, 200),  # exercise_bike
    (250, 220, 120),  # lamp
    (60, 130, 90),  # armchair
    (190, 150, 100),  # coffee_table
    (230, 230, 240),  # washing_machine
    (120, 100, 90),  # cabinet
    (170, 130, 90),  # nightstand
    (240, 120, 60),  # toy_box
    (230, 30, 30),  # robot
)
ROOM_COLORS: dict[str, tuple[int, int, int]] = {
    "bedroom": (196, 214, 240),
    "kids_bedroom": (250, 214, 230),
    "kitchen": (250, 236, 190),
    "bathroom": (200, 240, 240),
    "living_room": (214, 240, 200),
    "dining_room": (245, 222, 200),
    "study": (226, 214, 245),
    "gym": (240, 200, 200),
    "hallway": (232, 232, 226),
    "laundry": (210, 225, 215),
    "storage": (215, 205, 195),
}
assert len(CLASS_COLORS) == NUM_CLASSES
assert set(ROOM_COLORS) == set(ROOM_TYPES)
