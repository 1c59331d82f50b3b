# Where people hold each ContactDB `use` object TO USE IT: the grasp modes of the synthetic
# contact maps (contacthandover.contacts.synthetic). Coordinates are metres in the frame of the
# object's mesh file as the assets store it (ContactDB STL, centred; banana: YCB textured.obj).
# Regions were placed by looking at `scripts/draw_object_axes.py --regions` renders.
#
# Per object:
#   pick: one        one mode per participant, drawn by `weight`
#         all        every mode at once (one hand touching two places, e.g. scissors rings)
#         two_hands  every mode (one per hand) with probability p_both, else one by weight
# Per mode:
#   p0, p1           segment on which the hand centre is drawn (+ jitter_m)
#   axis             grasp axis direction (default p1 - p0): the palm breadth runs along it
#   kind: wrap       the axis runs inside the held part (or through a ring's hole): the hand
#                    wraps the part; fingers also touch neighbouring surfaces within gap_m
#         body       the axis runs through a large body: the hand touches the outermost
#                    surface seen from outside, around the approach side
#   approach         palm side, a direction perpendicular to the axis; null = any side
#   spread_deg       s.d. of the palm side's rotation about the axis between participants
#   reach_m          nothing farther than this from the axis is touched
#   wrap_deg         largest angle about the axis from the palm side that fingers reach
#   grip: power      contact band along the axis = palm breadth x band_scale
#         pinch      contact band = two fingertip widths (about 2.5 cm) x band_scale
#   touch: hand      palm and fingers touch (default); tips: only the fingertips, at both
#                    ends of the wrapped arc (thumb on one side, fingers on the other)
#
# Calibration (synthetic-v3): the real ContactDB maps of ../shared/contact_real (one person
# per object, docs/contacts/synthetic_vs_real.md) show people touch about half of what the
# v2 outlines covered: fingertip grips for small round parts (light bulb, door knob), side
# grips (mouse), grips towards the end of long bodies (toothpaste, flashlight), fingers only
# on the inner side of rings (scissors). The modes below model those ways of holding, with
# weights for how often they occur; they are not copies of the real maps.
#   why              one-line rationale

apple:
  pick: one
  modes:
    - {name: body, kind: body, p0: [0, 0, -0.015], p1: [0, 0, 0.015], approach: null,
       reach_m: 0.06, wrap_deg: 100, grip: power, band_scale: 0.65, weight: 0.7,
       why: "eaten held in one hand, fingers around the middle of the fruit"}
    - {name: fingertips, kind: body, p0: [0, 0, -0.01], p1: [0, 0, 0.015], approach: null,
       reach_m: 0.06, wrap_deg: 130, grip: power, band_scale: 0.6, touch: tips, weight: 0.3,
       why: "others hold it by the fingertips, palm off the fruit"}
banana:
  pick: one
  modes:
    - {name: middle, kind: wrap, p0: [-0.027, -0.04, 0.018], p1: [-0.005, 0.02, 0.018],
       approach: [-1, 0.3, 0], spread_deg: 40, reach_m: 0.035, wrap_deg: 180, grip: power,
       weight: 0.6, why: "held around the lower half of the curve while eating/peeling"}
    - {name: stem_end, kind: wrap, p0: [0.015, 0.055, 0.018], p1: [0.04, 0.07, 0.018],
       approach: null, reach_m: 0.03, wrap_deg: 180, grip: pinch, band_scale: 1.6,
       weight: 0.4, why: "stem end pinched to peel it"}
binoculars:
  pick: two_hands
  p_both: 0.92
  modes:
    - {name: left_barrel, kind: body, p0: [-0.05, 0.0, -0.025], p1: [-0.05, 0.0, 0.025],
       approach: [-1, 0, 0], spread_deg: 20, reach_m: 0.04, wrap_deg: 110, grip: power,
       band_scale: 0.8, weight: 0.5, why: "one hand wraps each barrel from the outside"}
    - {name: right_barrel, kind: body, p0: [0.05, 0.0, -0.025], p1: [0.05, 0.0, 0.025],
       approach: [1, 0, 0], spread_deg: 20, reach_m: 0.04, wrap_deg: 110, grip: power,
       band_scale: 0.8, weight: 0.5, why: "one hand wraps each barrel from the outside"}
bowl:
  pick: two_hands
  p_both: 0.75
  modes:
    - {name: left_side, kind: body, p0: [-0.055, -0.025, 0.0], p1: [-0.055, 0.025, 0.0],
       approach: [-1, 0, -0.3], spread_deg: 20, reach_m: 0.075, wrap_deg: 115, grip: power,
       band_scale: 1.4, weight: 0.5, why: "held at the side (rim and outer wall) to eat or pour"}
    - {name: right_side, kind: body, p0: [0.055, -0.025, 0.0], p1: [0.055, 0.025, 0.0],
       approach: [1, 0, -0.3], spread_deg: 20, reach_m: 0.075, wrap_deg: 115, grip: power,
       band_scale: 1.4, weight: 0.5, why: "second hand on the opposite side"}
camera:
  pick: two_hands
  p_both: 0.88
  modes:
    - {name: right_grip, kind: body, p0: [0.045, 0, -0.015], p1: [0.045, 0, 0.015],
       approach: [1, 0, 0], spread_deg: 15, reach_m: 0.035, wrap_deg: 100, grip: power,
       band_scale: 0.8, weight: 0.6, why: "right hand on the grip end, index finger on the shutter"}
    - {name: left_end, kind: body, p0: [-0.045, 0, -0.015], p1: [-0.045, 0, 0.015],
       approach: [-1, 0, 0], spread_deg: 15, reach_m: 0.035, wrap_deg: 100, grip: power,
       band_scale: 0.8, weight: 0.4, why: "left hand steadies the other end"}
cell_phone:
  pick: one
  modes:
    - {name: one_hand, kind: wrap, p0: [-0.03, 0, 0], p1: [0.02, 0, 0], approach: [0, 0, -1],
       spread_deg: 25, reach_m: 0.035, wrap_deg: 120, grip: power, band_scale: 0.8,
       weight: 0.6, why: "held in one palm, fingers around the sides, thumb on the screen"}
    - {name: edges, kind: wrap, p0: [-0.03, 0, 0], p1: [0.02, 0, 0], approach: [0, 0, -1],
       spread_deg: 20, reach_m: 0.04, wrap_deg: 100, grip: power, touch: tips, weight: 0.4,
       why: "typing with the thumb: the phone rests on the fingertips along its edges"}
cup:
  pick: one
  modes:
    - {name: body, kind: body, p0: [0, 0, -0.015], p1: [0, 0, 0.02], approach: null,
       reach_m: 0.07, wrap_deg: 120, grip: power, band_scale: 0.65, weight: 0.7,
       why: "drinking: one hand around the cup's body"}
    - {name: fingers, kind: body, p0: [0, 0, -0.01], p1: [0, 0, 0.025], approach: null,
       reach_m: 0.07, wrap_deg: 130, grip: power, band_scale: 0.7, touch: tips, weight: 0.3,
       why: "a hot drink: fingertips on one side, thumb on the other"}
door_knob:
  pick: one
  modes:
    - {name: knob, kind: body, p0: [0, 0, 0.028], p1: [0, 0, 0.038], approach: null,
       reach_m: 0.07, wrap_deg: 150, grip: power, band_scale: 0.4, weight: 0.5,
       why: "turning: fingers and palm around the knob's head"}
    - {name: fingertips, kind: body, p0: [0, 0, 0.03], p1: [0, 0, 0.04], approach: null,
       reach_m: 0.07, wrap_deg: 160, grip: power, band_scale: 0.5, touch: tips, weight: 0.5,
       why: "turning: fingertips around the rim of the knob's head"}
eyeglasses:
  pick: two_hands
  p_both: 0.85
  modes:
    - {name: left_temple, kind: wrap, p0: [-0.064, -0.028, 0.005], p1: [-0.064, -0.012, 0.005],
       approach: [-1, 0, 0], spread_deg: 30, reach_m: 0.018, wrap_deg: 180, grip: pinch,
       band_scale: 1.5, weight: 0.5, why: "putting them on: each temple pinched near the hinge"}
    - {name: right_temple, kind: wrap, p0: [0.064, -0.028, 0.005], p1: [0.064, -0.012, 0.005],
       approach: [1, 0, 0], spread_deg: 30, reach_m: 0.018, wrap_deg: 180, grip: pinch,
       band_scale: 1.5, weight: 0.5, why: "putting them on: each temple pinched near the hinge"}
flashlight:
  pick: one
  modes:
    - {name: body, kind: wrap, p0: [0, 0, 0.0], p1: [0, 0, 0.055], approach: null,
       reach_m: 0.03, wrap_deg: 180, grip: power, band_scale: 0.8, weight: 1.0,
       why: "power grasp on the barrel towards the tail, thumb on the switch, head free"}
flute:
  pick: two_hands
  p_both: 0.95
  modes:
    - {name: left_hand, kind: wrap, p0: [-0.065, 0, 0], p1: [-0.045, 0, 0], approach: [0, 0, -1],
       spread_deg: 30, reach_m: 0.015, wrap_deg: 180, grip: power, band_scale: 0.8,
       weight: 0.5, why: "playing: one hand's fingers cover the holes near one end"}
    - {name: right_hand, kind: wrap, p0: [0.045, 0, 0], p1: [0.065, 0, 0], approach: [0, 0, -1],
       spread_deg: 30, reach_m: 0.015, wrap_deg: 180, grip: power, band_scale: 0.8,
       weight: 0.5, why: "the other hand's fingers cover the holes near the other end"}
hammer:
  pick: one
  modes:
    - {name: handle, kind: wrap, p0: [0.055, 0, 0], p1: [0.095, 0, 0], approach: [0, 1, 0],
       spread_deg: 40, reach_m: 0.03, wrap_deg: 180, grip: power, weight: 1.0,
       why: "hammering: power grasp on the handle, away from the head"}
headphones:
  pick: two_hands
  p_both: 0.92
  modes:
    - {name: left_cup, kind: body, p0: [-0.052, -0.04, 0], p1: [-0.052, -0.015, 0],
       approach: [-1, 0, 0], spread_deg: 15, reach_m: 0.035, wrap_deg: 80, grip: power,
       band_scale: 0.7, weight: 0.5, why: "putting on: each ear cup held from the outside"}
    - {name: right_cup, kind: body, p0: [0.052, -0.04, 0], p1: [0.052, -0.015, 0],
       approach: [1, 0, 0], spread_deg: 15, reach_m: 0.035, wrap_deg: 80, grip: power,
       band_scale: 0.7, weight: 0.5, why: "putting on: each ear cup held from the outside"}
knife:
  pick: one
  modes:
    - {name: handle, kind: wrap, p0: [0.005, -0.075, 0], p1: [0.005, -0.06, 0],
       approach: [-1, 0, 0], spread_deg: 30, reach_m: 0.025, wrap_deg: 180, grip: power,
       weight: 1.0, why: "cutting: power grasp on the handle, blade free"}
light_bulb:
  pick: one
  modes:
    - {name: glass, kind: body, p0: [0.012, 0, 0], p1: [0.025, 0, 0], approach: null,
       reach_m: 0.05, wrap_deg: 150, grip: power, band_scale: 0.5, touch: tips, weight: 0.5,
       why: "screwing in: fingertips around the glass bulb, base free"}
    - {name: cupped, kind: body, p0: [0.015, 0, 0], p1: [0.025, 0, 0], approach: null,
       reach_m: 0.05, wrap_deg: 120, grip: power, band_scale: 0.4, weight: 0.5,
       why: "some cup the glass in the palm"}
mouse:
  pick: one
  modes:
    - {name: palm_on_top, kind: body, p0: [-0.005, -0.006, -0.01], p1: [0.005, 0.006, -0.01],
       approach: [0, 0, 1], spread_deg: 10, reach_m: 0.07, wrap_deg: 75, grip: power, axis: [0, 1, 0],
       band_scale: 0.8, weight: 0.5,
       why: "palm on the hump, fingers on the buttons, thumb and pinky on the sides"}
    - {name: claw, kind: body, p0: [-0.02, 0, 0], p1: [0.015, 0, 0], axis: [1, 0, 0],
       approach: [0, 0, 1], spread_deg: 10, reach_m: 0.08, wrap_deg: 110, grip: pinch,
       band_scale: 2.0, touch: tips, weight: 0.5,
       why: "claw grip: palm off the top, the thumb on one side wall and the ring and little
         fingers on the other"}
mug:
  pick: one
  modes:
    - {name: handle, kind: wrap, p0: [0.067, 0, -0.01], p1: [0.067, 0, 0.015], approach: [1, 0, 0],
       spread_deg: 25, reach_m: 0.055, wrap_deg: 180, gap_m: 0.04, grip: power, band_scale: 1.2,
       weight: 0.55,
       why: "drinking: fingers through the handle, some touch the body beside it"}
    - {name: body, kind: body, p0: [-0.005, 0, -0.01], p1: [-0.005, 0, 0.015], approach: [-1, 0, 0],
       spread_deg: 50, reach_m: 0.07, wrap_deg: 120, grip: power, band_scale: 0.75, weight: 0.45,
       why: "many hold a mug around its body instead, like a cup (hot drinks aside)"}
pan:
  pick: one
  modes:
    - {name: handle, kind: wrap, p0: [0.105, 0, 0.009], p1: [0.125, 0, 0.012], approach: [0, 0, 1],
       spread_deg: 30, reach_m: 0.025, wrap_deg: 180, grip: power, band_scale: 1.1, weight: 1.0,
       why: "cooking: power grasp on the handle"}
ps_controller:
  pick: two_hands
  p_both: 0.95
  modes:
    - {name: left_grip, kind: body, p0: [-0.055, -0.012, 0], p1: [-0.06, -0.032, 0],
       approach: [-0.6, -0.3, -0.75], spread_deg: 15, reach_m: 0.045, wrap_deg: 150,
       grip: power, band_scale: 0.6, weight: 0.5,
       why: "playing: each hand around one grip, thumb on top"}
    - {name: right_grip, kind: body, p0: [0.055, -0.012, 0], p1: [0.06, -0.032, 0],
       approach: [0.6, -0.3, -0.75], spread_deg: 15, reach_m: 0.045, wrap_deg: 150,
       grip: power, band_scale: 0.6, weight: 0.5,
       why: "playing: each hand around one grip, thumb on top"}
scissors:
  pick: all
  modes:
    - {name: thumb_ring, kind: wrap, p0: [-0.017, 0.02, 0], p1: [-0.017, 0.035, 0],
       approach: [-1, 0, 0], spread_deg: 40, reach_m: 0.012, wrap_deg: 180, gap_m: 0.02,
       grip: pinch, band_scale: 1.0, weight: 0.5, axis: [0, 0, 1],
       why: "cutting: the thumb goes through one ring, touching its inner side"}
    - {name: finger_ring, kind: wrap, p0: [0.017, 0.02, 0], p1: [0.017, 0.035, 0],
       approach: [1, 0, 0], spread_deg: 40, reach_m: 0.012, wrap_deg: 180, gap_m: 0.02,
       grip: pinch, band_scale: 1.0, weight: 0.5, axis: [0, 0, 1],
       why: "cutting: index and middle fingers through the other ring, on its inner side"}
stapler:
  pick: one
  modes:
    - {name: press_top, kind: body, p0: [-0.01, -0.005, -0.015], p1: [0.035, 0.005, -0.015],
       approach: [0, 0, 1], spread_deg: 10, reach_m: 0.045, wrap_deg: 40, grip: power,
       axis: [0, 1, 0], band_scale: 0.6, weight: 0.4,
       why: "stapling: the palm's heel or fingers press on the top of the arm"}
    - {name: squeeze, kind: body, p0: [-0.01, 0, 0], p1: [0.015, 0, 0], approach: [0, 0, 1],
       spread_deg: 20, reach_m: 0.04, wrap_deg: 180, grip: power, band_scale: 0.7,
       weight: 0.6, why: "hand-held stapling: squeezed between palm (top) and fingers (base)"}
toothbrush:
  pick: one
  modes:
    - {name: handle, kind: wrap, p0: [0.03, 0.004, 0], p1: [0.07, 0.007, 0], approach: [0, 0, 1],
       spread_deg: 40, reach_m: 0.02, wrap_deg: 180, grip: power, weight: 1.0,
       why: "brushing: power grasp on the handle, head free"}
toothpaste:
  pick: one
  modes:
    - {name: tube, kind: wrap, p0: [-0.06, 0, 0], p1: [0.01, 0, 0], approach: [0, 0, 1],
       spread_deg: 40, reach_m: 0.04, wrap_deg: 180, grip: power, weight: 1.0,
       why: "squeezing: the tube's body in the palm towards the crimped end, cap end free"}
utah_teapot:
  pick: two_hands
  p_both: 0.35
  modes:
    - {name: handle, kind: wrap, p0: [-0.1, 0, 0.005], p1: [-0.098, 0, 0.025], approach: [-1, 0, 0],
       spread_deg: 25, reach_m: 0.045, wrap_deg: 180, gap_m: 0.035, grip: power, weight: 0.9,
       why: "pouring: fingers through the handle"}
    - {name: lid_knob, kind: body, p0: [0, 0, 0.05], p1: [0, 0, 0.055], approach: [0, 0, 1],
       spread_deg: 5, reach_m: 0.03, wrap_deg: 80, grip: pinch, weight: 0.1, axis: [1, 0, 0],
       why: "the other hand holds the lid on while pouring"}
water_bottle:
  pick: two_hands
  p_both: 0.55
  modes:
    - {name: body, kind: body, p0: [0, 0, -0.02], p1: [0, 0, 0.02], approach: null,
       reach_m: 0.05, wrap_deg: 140, grip: power, band_scale: 0.8, weight: 0.8,
       why: "drinking: one hand around the body"}
    - {name: cap, kind: body, p0: [0, 0, 0.068], p1: [0, 0, 0.072], approach: null,
       reach_m: 0.03, wrap_deg: 180, grip: pinch, band_scale: 0.6, weight: 0.2,
       why: "opening: the other hand's fingertips twist the cap"}
wine_glass:
  pick: one
  modes:
    - {name: stem, kind: wrap, p0: [0, 0, -0.085], p1: [0, 0, -0.055], approach: null,
       reach_m: 0.02, wrap_deg: 180, gap_m: 0.0, grip: pinch, band_scale: 2.0, weight: 0.4,
       why: "drinking: fingers around the stem"}
    - {name: bowl, kind: body, p0: [0, 0, -0.01], p1: [0, 0, 0.01], approach: null,
       reach_m: 0.06, wrap_deg: 130, grip: power, band_scale: 0.75, weight: 0.6,
       why: "others cup the bowl of the glass"}
hand:
  unavailable: "ContactDB's 'hand' mesh is not in the assets, so no map can be placed on it"
