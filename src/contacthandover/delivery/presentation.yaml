# How objects must be presented to the receiver (issue 17), read by
# contacthandover.delivery.constraints. Axes are unit directions in the frame of the object's
# mesh file as the assets store it (ContactDB STL, centred), the frame of T_world_obj.
#
# upright:  open containers; their `up` axis must stay within constraints.upright_max_deg of
#           world +z at the handover (nothing spills). Every ContactDB container mesh here is
#           stored standing on its base with the opening at +z (mesh bounds checked with
#           trimesh: the mug's handle lies along +x, the pan's handle along +x, flat in z).
# blade:    objects with a blade or point; `tip` is the direction from the handle to the tip
#           (knife: handle at y = -0.075..-0.06 in use_grasps.yaml, blade along +y; scissors:
#           finger rings at y = +0.032..+0.038, blades along -y). The angle between `tip` and
#           the horizontal direction from the object to the receiver's body axis must exceed
#           constraints.blade_min_deg.
upright:
  cup: {up: [0, 0, 1]}
  mug: {up: [0, 0, 1]}
  bowl: {up: [0, 0, 1]}
  wine_glass: {up: [0, 0, 1]}
  utah_teapot: {up: [0, 0, 1]}
  pan: {up: [0, 0, 1]}
  water_bottle: {up: [0, 0, 1]}
blade:
  knife: {tip: [0, 1, 0]}
  scissors: {tip: [0, -1, 0]}
