"""The guidance parser on sentences a person would write (the generator's own sentences: test_grounded_guidance)."""

import pytest

from dexgys.language import parse_guidance
from dexgys.language.lexicon import category_parts

T, I, M, R, L, P = "thumb", "index", "middle", "ring", "little", "palm"  # noqa: E741 (I: the index finger)
FIVE = (T, I, M, R, L)

# (category, sentence, expected contacts, expected avoid, approach, grasp type, count, tips)
FREE_FORM = [
    (
        "mug",
        "pick up the mug by its handle with your thumb and index finger",
        {"handle": (T, I)},
        (),
        None,
        None,
        None,
        (),
    ),
    ("bottle", "grab the bottle from above", {}, (), "above", None, None, ()),
    ("knife", "hold the knife by the handle, keep away from the blade", {}, ("blade",), None, None, None, ()),
    (
        "trigger_sprayer",
        "Press the trigger with your pointer finger and wrap the rest of your fingers around the bottle.",
        {"trigger": (I,), "body": (T, M, R, L)},
        (),
        None,
        "index_press",
        None,
        (),
    ),
    (
        "lotion_pump",
        "To use a lotion pump, press down on the pump head with your forefinger while holding the bottle "
        "with your other fingers.",
        {"pump_head": (I,)},
        (),
        None,
        "index_press",
        None,
        (),
    ),
    ("cup", "Use two fingers to pinch the rim of the cup from the side.", {}, (), "side", "precision_pinch", 2, ()),
    (
        "teapot",
        "Hook your index and middle fingers through the teapot's handle and put your thumb on the lid.",
        {"handle": (I, M), "lid": (T,)},
        (),
        None,
        "hook",
        None,
        (),
    ),
    (
        "bottle",
        "Pinch the cap between the tips of your thumb and forefinger, avoiding the neck.",
        {"cap": (T, I)},
        ("neck",),
        None,
        "precision_pinch",
        None,
        (T, I),
    ),
    (
        "knife",
        "Don't touch the blade; hold the handle with all five fingers from the side.",
        {"handle": FIVE},
        ("blade",),
        "side",
        None,
        None,
        (),
    ),
    (
        "power_drill",
        "Grip the drill handle firmly in your fist and squeeze the trigger with your forefinger.",
        {"trigger": (I,)},
        (),
        None,
        "index_press",
        None,
        (),
    ),
    ("wineglass", "Take the wine glass by the stem using a three-finger tripod grip.", {}, (), None, "tripod", 3, ()),
    (
        "bowl",
        "With your palm facing down, grab the bowl by the rim with your thumb, index and middle fingers.",
        {"rim": (T, I, M)},
        (),
        "above",
        None,
        None,
        (),
    ),
    (
        "lotion_pump",
        "Push down the pump with your index fingertip while your thumb holds the collar.",
        {"pump_head": (I,), "collar": (T,)},
        (),
        None,
        "index_press",
        None,
        (I,),
    ),
    (
        "flashlight",
        "Turn on the flashlight by pressing the button with your thumb while the other fingers wrap around the body.",
        {"button": (T,), "body": (I, M, R, L)},
        (),
        None,
        "power_wrap",
        None,
        (),
    ),
    (
        "screwdriver",
        "grasp the screwdriver handle with thumb and index, not the shaft",
        {"handle": (T, I)},
        ("shaft",),
        None,
        None,
        None,
        (),
    ),
    (
        "trigger_sprayer",
        "Place your index finger on the trigger, thumb on the head, and the remaining fingers around the bottle.",
        {"trigger": (I,), "head": (T,), "body": (M, R, L)},
        (),
        None,
        None,
        None,
        (),
    ),
    (
        "flashlight",
        "Your thumb should rest on the button and your other fingers should hold the body.",
        {"button": (T,), "body": (I, M, R, L)},
        (),
        None,
        None,
        None,
        (),
    ),
    (
        "power_drill",
        "hold the drill by the handle and pull the trigger with your index finger, keeping your thumb away "
        "from the chuck",
        {"trigger": (I,)},
        ("chuck",),
        None,
        "index_press",
        None,
        (),
    ),
    (
        "scissors",
        "Hold the scissors by the blades with your thumb and forefinger so you can hand them over safely.",
        {"blade": (T, I)},
        (),
        None,
        None,
        None,
        (),
    ),
    (
        "fryingpan",
        "Lift the frying pan from underneath with your whole hand, without touching the handle.",
        {},
        ("handle",),
        "below",
        None,
        None,
        (),
    ),
    (
        "mug",
        "Grab the mug from the top with your pinky and ring finger on the body, keep your fingers off the handle.",
        {"body": (R, L)},
        ("handle",),
        "above",
        None,
        None,
        (),
    ),
    (
        "knife",
        "Pass the knife handle first, holding the blade flat between your thumb and the side of your index "
        "finger in a key grip.",
        {"blade": (T, I)},
        (),
        None,
        "lateral_pinch",
        None,
        (),
    ),
    (
        "game_controller",
        "Hold the controller's grips in both palms and press the buttons with your thumb.",
        {"grip": (P,), "button": (T,)},
        (),
        None,
        None,
        None,
        (),
    ),
]


@pytest.mark.parametrize("category,text,contacts,avoid,approach,grasp,count,tips", FREE_FORM)
def test_free_form_sentences(category, text, contacts, avoid, approach, grasp, count, tips):
    p = parse_guidance(text, list(category_parts()[category]), category)
    assert p.contacts == contacts
    assert p.avoid == avoid
    assert (p.approach, p.grasp_type, p.finger_count, p.tips) == (approach, grasp, count, tips)


def test_fingers_without_a_named_part_are_kept():
    p = parse_guidance("Pick up the mug with your thumb and index finger", ["body", "handle"], "mug")
    assert p.contacts == {} and p.fingers == (T, I) and p.parts == ()


def test_finger_synonyms_and_shared_plurals():
    parts = ["body", "handle"]
    cases = {
        "hold the handle with your first finger": (I,),
        "hold the handle with your pinkie and small finger": (L,),
        "hold the handle with your middle, ring and little fingers": (M, R, L),
        "hold the handle with your thumb and all four fingers": FIVE,
        "hold the handle with your four fingers and your palm": (I, M, R, L, P),
        "hold the handle with your whole hand": (*FIVE, P),
        "hold the handle with thumb, index and middle": (T, I, M),
    }
    for text, fingers in cases.items():
        assert parse_guidance(text, parts).contacts == {"handle": fingers}, text


def test_grip_is_a_part_only_after_a_determiner():
    parts = ["head", "handle", "grip"]
    assert parse_guidance("grip the handle with your thumb", parts).contacts == {"handle": (T,)}
    assert parse_guidance("hold the grip in a power grip with your thumb", parts).contacts == {"grip": (T,)}
    # Without a "grip" part, "the grip" is the handle (a synonym that names no other part).
    assert parse_guidance("hold the grip with your palm", ["blade", "handle"]).contacts == {"handle": (P,)}


def test_object_nouns_are_not_parts():
    parts = list(category_parts()["trigger_sprayer"])
    p = parse_guidance("To use a trigger sprayer, hold the spray bottle with your palm.", parts, "trigger_sprayer")
    assert p.parts == () and p.contacts == {}
    p = parse_guidance("Squeeze the trigger of the trigger sprayer with your index finger.", parts, "trigger_sprayer")
    assert p.contacts == {"trigger": (I,)} and p.grasp_type == "index_press"


def test_part_words_override_and_plurals():
    p = parse_guidance("put your thumbs on the buttons", ["body", "button"])
    assert p.contacts == {"button": (T,)}
    p = parse_guidance("rest your palm on the bottle", ["body", "trigger"], part_words={"body": "bottle"})
    assert p.contacts == {"body": (P,)}


def test_negations():
    parts = ["body", "spout", "lid", "handle"]
    cases = {
        "hold the handle without touching the spout or the lid": ("spout", "lid"),
        "avoid the spout and hold the handle with your thumb": ("spout",),
        "hold the handle rather than the body": ("body",),
        "hold the handle, but do not touch the lid": ("lid",),
        "your thumb should not touch the spout; grip the handle": ("spout",),
        "stay clear of the body and the lid while you hold the handle": ("body", "lid"),
    }
    for text, avoid in cases.items():
        p = parse_guidance(text, parts)
        assert p.avoid == avoid, text
        assert "handle" in p.parts and not set(p.avoid) & set(p.contacts), text
    assert parse_guidance("keep your thumb away from the spout", parts).fingers == ()


def test_counts_are_numbers_of_fingers_not_finger_groups():
    parts = ["body"]
    assert parse_guidance("hold the body with three fingers", parts).finger_count == 3
    assert parse_guidance("use a two-finger pinch on the body", parts).finger_count == 2
    assert parse_guidance("hold the body with only your thumb and index finger", parts).finger_count == 2
    assert parse_guidance("hold the body with all five fingers", parts).finger_count is None
    assert parse_guidance("hold the body with your four fingers", parts).finger_count is None


def test_approach_words():
    parts = ["body"]
    for text, direction in {
        "come down onto the body": "above",
        "grab it overhead": "above",
        "take it from underneath": "below",
        "with your palm up, hold the body": "below",
        "hold the body sideways": "side",
        "reach in from the left": "side",
        "hold the body below the rim": None,
        "pinch the top of the body": None,
    }.items():
        assert parse_guidance(text, parts).approach == direction, text
