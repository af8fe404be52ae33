<!-- An example host scene for twin (docs/twin.md, "The twin in your own model"), in SI units for
     the SI arms (models/arms/si_one_ring.toml, L = 0.3 m): a carriage on a horizontal rail
     (slide joint "rail", driven by the position actuator "rail_drive"), sensors of the rail,
     and a table. The arm hangs from the site "arm_mount" under the carriage, pointing down (the
     site's z axis is the arm's d3 at the clamp; quat "0 1 0 0" turns z to -z). The twin sets the
     simulation options (timestep, solver, gravity from the scenario's [loads]). -->
<mujoco model="gantry">
  <worldbody>
    <light name="sun" pos="0 -1 2" dir="0 0.5 -1" directional="true"/>
    <geom name="table" type="box" pos="0 0 0.025" size="0.4 0.4 0.025" rgba="0.5 0.45 0.4 1"/>
    <body name="rail" pos="0 0 0.5">
      <geom name="rail_beam" type="box" size="0.5 0.01 0.01" rgba="0.3 0.3 0.35 1"
            contype="0" conaffinity="0"/>
      <body name="carriage" pos="0 0 -0.03">
        <joint name="rail" type="slide" axis="1 0 0" range="-0.4 0.4" damping="20"/>
        <geom name="carriage_box" type="box" size="0.03 0.03 0.015" mass="1"
              rgba="0.2 0.4 0.7 1" contype="0" conaffinity="0"/>
        <site name="arm_mount" pos="0 0 -0.015" quat="0 1 0 0" size="0.01"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="rail_drive" joint="rail" kp="50" ctrlrange="-0.4 0.4"/>
  </actuator>
  <sensor>
    <jointpos name="rail_pos" joint="rail"/>
    <actuatorfrc name="rail_force" actuator="rail_drive"/>
  </sensor>
</mujoco>
