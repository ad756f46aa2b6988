<!--
  The paper's two-link arm (sec:simulation) as an MJCF model: ptirl's TwoLinkManipulator with
  its default parameters, so that the MuJoCo plant and the built-in one are the same ODE.

  Links hang along -z from hinges about y (q = 0: hanging down, the origin), centres of mass
  lc1 = lc2 = 0.5 m below each hinge, l1 = 0.35 g / 2.6 m, g = 9.81 m/s²; the masses m1, m2
  and the inertias I1, I2 about the centres of mass solve the closed form's coefficients
  (M11 = a + 2b cos q2, M12 = c + b cos q2, M22 = c, G as in TwoLinkManipulator)
      a − c = m1 lc1² + I1 + m2 l1² = 1.90,  b = m2 l1 lc2 = 0.35,  c = m2 lc2² + I2 = 0.80,
      g (m1 lc1 + m2 l1) = 8.5,  g m2 lc2 = 2.6,
  with viscous joint damping D = diag(0.12, 0.08) and one motor (gear 1) per joint.
-->
<mujoco model="ptirl two-link arm">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81" timestep="0.001" integrator="RK4">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="link1">
      <joint name="shoulder" type="hinge" axis="0 1 0" damping="0.12"/>
      <inertial pos="0 0 -0.5" mass="0.3329255861365954"
                diaginertia="0.8923647573120049 0.8923647573120049 0.8923647573120049"/>
      <geom type="capsule" fromto="0 0 0 0 0 -1.320576923076923" size="0.04" mass="0"/>
      <body name="link2" pos="0 0 -1.320576923076923">
        <joint name="elbow" type="hinge" axis="0 1 0" damping="0.08"/>
        <inertial pos="0 0 -0.5" mass="0.5300713557594291"
                  diaginertia="0.6674821610601428 0.6674821610601428 0.6674821610601428"/>
        <geom type="capsule" fromto="0 0 0 0 0 -1" size="0.04" mass="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder" joint="shoulder" gear="1"/>
    <motor name="elbow" joint="elbow" gear="1"/>
  </actuator>
</mujoco>
