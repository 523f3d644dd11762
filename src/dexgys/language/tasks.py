"""Task words: what a person does with each object for each intent ("to drink from it", "to cut bread with it").

Each entry is (key, verb phrase) where {obj} stands for the object ("the mug" or "it"). A phrase never names a
part, a finger, a direction or a grasp cue, so stating a task changes nothing else a parser reads.
"""

from __future__ import annotations

# Per category, per OakInk intent id: "0001" use, "0002" hold, "0003" lift up, "0004" hand over.
_USE: dict[str, tuple[tuple[str, str], ...]] = {
    "mug": (
        ("drink", "drink from {obj}"),
        ("sip", "take a sip from {obj}"),
        ("coffee", "drink your coffee from {obj}"),
    ),
    "cup": (("drink", "drink from {obj}"), ("sip", "take a sip from {obj}")),
    "bottle": (("open", "open {obj}"), ("pour", "pour water from {obj}"), ("drink", "drink from {obj}")),
    "lotion_pump": (("dispense", "dispense some lotion from {obj}"), ("lotion", "get some lotion out of {obj}")),
    "trigger_sprayer": (
        ("spray", "spray some water with {obj}"),
        ("plants", "spray the plants with {obj}"),
        ("mist", "mist the plants with {obj}"),
    ),
    "wineglass": (
        ("drink", "drink wine from {obj}"),
        ("sip", "take a sip of wine from {obj}"),
        ("toast", "raise {obj} for a toast"),
    ),
    "bowl": (("eat", "eat soup from {obj}"), ("serve", "serve food in {obj}")),
    "teapot": (("pour", "pour tea from {obj}"), ("pour_cup", "pour a cup of tea with {obj}")),
    "fryingpan": (("cook", "cook with {obj}"), ("fry", "fry an egg in {obj}"), ("flip", "flip a pancake in {obj}")),
    "knife": (
        ("cut", "cut bread with {obj}"),
        ("slice", "slice vegetables with {obj}"),
        ("chop", "chop an onion with {obj}"),
    ),
    "hammer": (("nail", "hammer a nail in with {obj}"), ("drive", "drive a nail with {obj}")),
    "screwdriver": (("turn", "turn a screw with {obj}"), ("tighten", "tighten a screw with {obj}")),
    "pincer": (
        ("remove", "remove a nail with {obj}"),
        ("wire", "cut a wire with {obj}"),
        ("bend", "bend a wire with {obj}"),
    ),
    "scissors": (("cut", "cut paper with {obj}"), ("trim", "trim a sheet of paper with {obj}")),
    "power_drill": (("drill", "drill a hole with {obj}"), ("screw", "drive in a screw with {obj}")),
    "game_controller": (("play", "play a game with {obj}"), ("video_game", "play a video game with {obj}")),
    "flashlight": (("turn_on", "turn {obj} on"), ("light", "light up a dark room with {obj}")),
    "headphones": (("put_on", "put {obj} on"), ("music", "listen to music with {obj}")),
}
_HOLD = (("steady", "keep {obj} steady"), ("still", "hold {obj} still"))
_UPRIGHT = ("mug", "cup", "bottle", "lotion_pump", "trigger_sprayer", "wineglass", "bowl", "teapot")
_LIFT = (
    ("pick_up", "pick {obj} up from the table"),
    ("lift_table", "lift {obj} from the table"),
    ("carry", "carry {obj} to another place"),
)
_HANDOVER = (
    ("pass", "pass {obj} to someone"),
    ("give", "give {obj} to someone"),
    ("friend", "hand {obj} to a friend"),
    ("offer", "offer {obj} to another person"),
)
_SHARP = ("knife", "scissors", "screwdriver", "pincer")


def tasks_for(category: str, action_id: str) -> tuple[tuple[str, str], ...]:
    """The (key, verb phrase) tasks that fit a category and intent; empty where none fits."""
    if action_id == "0001":
        return _USE.get(category, ())
    if action_id == "0002":
        upright = (("upright", "keep {obj} upright"),) if category in _UPRIGHT else ()
        return _HOLD + upright
    if action_id == "0003":
        return _LIFT
    if action_id == "0004":
        safe = (("pass_safely", "pass {obj} safely to someone"),) if category in _SHARP else ()
        return _HANDOVER + safe
    return ()


def task_categories() -> tuple[str, ...]:
    """Categories with their own use-task words."""
    return tuple(_USE)
