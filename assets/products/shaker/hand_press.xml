<!-- The hand press of the shaker's Press_Glass (a bench arbor press), a fixture of the cell composed
     by cell/scene.py at [fixtures.hand_press] of product.toml: the frame of its one top body stands
     on the table top at the fixture's centre, and every name here is prefixed with `hand_press_`
     (the frames `hand_press.knob` and `hand_press.bed` of skills.toml).

     A base plate (the bed: 210 x 120 mm, reaching 105 mm towards the robot from the press axis, so
     that a glass on its foot slides 86 mm out from under the ram, clear of its plate, and stays on
     the bed), a column at the back (+x) and a head; a lever on a hinge at the head, reaching out
     towards the centre line (-y: the knob in the left arm's reach, the side facing the robot free
     to draw the glass out), with a return spring (0.5 N m/rad preloaded 1 rad against its rest
     stop); a ram on a vertical slide geared to the lever (rack and pinion, pinion radius 40 mm:
     ram travel = 40 mm x lever angle, a force ratio of 3.75 at the knob's 150 mm). The ram travels
     30 mm from 15 mm above the rim of a glass on a foot on the bed (20 + 25 + 140 + 15 mm).
     Lever and ram masses are assumed (steel). -->
<mujoco model="hand_press">
  <compiler angle="radian"/>
  <default>
    <!-- Every surface of the cell: collision bit 1 against the robot's body, both arms and the
         pieces (assets/yumi/yumi.xml: 1 body and cell, 2 right arm, 4 left arm), and the stiff
         contacts that hold a piece (solref 0.004, solimp 0.99-0.999: shared/facts/physics.md). -->
    <default class="cell_surface">
      <geom contype="1" conaffinity="7" group="0" solref="0.004 1" solimp="0.99 0.999 0.001 0.5 2"
            rgba="0.5 0.52 0.55 1"/>
    </default>
  </default>
  <worldbody>
    <body name="body" childclass="cell_surface">
      <!-- Polypropylene on polished steel (0.25, assumed; PP on steel is 0.2-0.3): the glass on
           its foot, drawn out from under the ram by a cup 125 mm above the bed, slides instead of
           tipping (it tips where friction x height exceeds the foot's 40 mm radius). A priority,
           so that the bed's value holds rather than the larger of the pair. -->
      <geom name="base" type="box" pos="0 0 0.01" size="0.105 0.06 0.01" friction="0.25 0.005 0.0001"
            priority="1"/>
      <geom name="column" type="box" pos="0.085 0 0.15" size="0.02 0.02 0.13"/>
      <geom name="head" type="box" pos="0.0425 0 0.25" size="0.0625 0.025 0.03"/>
      <!-- Where a glass on its foot stands under the ram. -->
      <site name="bed" pos="0 0 0.02"/>
      <!-- The lever's frame turned so that its -x (where the knob is) reaches out at -90 degrees
           from world x; it turns about its -y, so that a positive angle takes the knob down. -->
      <body name="lever" pos="0 0 0.28" quat="0.7071067811865476 0 0 0.7071067811865476">
        <joint name="lever_hinge" type="hinge" axis="0 -1 0" range="0 0.75" stiffness="0.5"
               springref="-1" damping="0.05" armature="0.001"/>
        <geom name="lever_bar" type="capsule" pos="-0.075 0 0" size="0.008 0.075"
              quat="0.7071067811865476 0 0.7071067811865476 0" mass="0.15"/>
        <geom name="knob" type="sphere" pos="-0.15 0 0" size="0.015" rgba="0.8 0.1 0.1 1" mass="0.03"/>
        <!-- Where the arm pushes: the knob's top. -->
        <site name="knob" pos="-0.15 0 0.015"/>
      </body>
      <!-- The ram at rest, its plate 15 mm above the rim of a glass standing on a foot on the bed. -->
      <body name="ram" pos="0 0 0.2">
        <joint name="ram_slide" type="slide" axis="0 0 -1" range="0 0.03" damping="5"/>
        <geom name="ram_rod" type="cylinder" pos="0 0 0.025" size="0.012 0.025" mass="0.14"/>
        <geom name="ram_plate" type="cylinder" pos="0 0 0.003" size="0.04 0.003" mass="0.06"/>
      </body>
    </body>
  </worldbody>
  <!-- The lever and the ram run inside the head; a static parent does not filter its children's
       contacts. -->
  <contact>
    <exclude body1="lever" body2="ram"/>
    <exclude body1="lever" body2="body"/>
    <exclude body1="ram" body2="body"/>
  </contact>
  <equality>
    <!-- The rack and pinion: ram travel = pinion radius (0.04 m) x lever angle; stiff, or the
         coupling yields. -->
    <joint name="rack" joint1="ram_slide" joint2="lever_hinge" polycoef="0 0.04 0 0 0"
           solref="0.004 1" solimp="0.99 0.999 0.001 0.5 2"/>
  </equality>
</mujoco>
