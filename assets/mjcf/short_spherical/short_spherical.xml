<mujoco model="short_spherical">
  <compiler angle="radian"/>

  <option timestep="0.005" integrator="discrete" jacobian="dense">
    <flag contact="disable" refsafe="disable" island="disable"/>
  </option>

  <worldbody>
    <body name="mount" pos="0 0 0.03" quat="0.707107 0 0.707107 0">
      <geom name="holder" size="0.002 0.004 0.004" pos="-0.002 0 0" type="box" contype="0" conaffinity="0" rgba="0.3 0.3 0.35 1"/>
      <body name="link00">
        <inertial pos="0.000416667 0 0" mass="2.30584e-05" diaginertia="2.8823e-11 1.57459e-11 1.57459e-11"/>
        <geom name="link00" size="0.0015 0.000416667" pos="0.000416667 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
        <geom name="collider00" size="0.0015 0.00125" pos="0.00125 0 0" quat="0.707107 0 0.707107 0" type="capsule" conaffinity="2" group="3" rgba="0.3 0.6 0.9 0.3"/>
        <body name="link01" pos="0.000833333 0 0">
          <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
          <joint name="f00_beta" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871" axis="0 1 0"/>
          <joint name="f00_gamma" stiffness="0.677419" armature="1e-07" damping="0.0301971"/>
          <joint name="f00_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
          <geom name="link01" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
          <body name="link02" pos="0.00166667 0 0">
            <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
            <joint name="f01_beta" stiffness="0.677419" armature="1e-07" damping="0.0301971" axis="0 1 0"/>
            <joint name="f01_gamma" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871"/>
            <joint name="f01_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
            <geom name="link02" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
            <geom name="collider02" size="0.0015 0.00166667" pos="0.00166667 0 0" quat="0.707107 0 0.707107 0" type="capsule" conaffinity="2" group="3" rgba="0.3 0.6 0.9 0.3"/>
            <site name="segment00" size="0.0002" pos="0.000833333 0 0"/>
            <site name="fbg0" size="0.0002" pos="0.00125 0 0"/>
            <body name="link03" pos="0.00166667 0 0">
              <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
              <joint name="f02_beta" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871" axis="0 1 0"/>
              <joint name="f02_gamma" stiffness="0.677419" armature="1e-07" damping="0.0301971"/>
              <joint name="f02_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
              <geom name="link03" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
              <body name="link04" pos="0.00166667 0 0">
                <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                <joint name="f03_beta" stiffness="0.677419" armature="1e-07" damping="0.0301971" axis="0 1 0"/>
                <joint name="f03_gamma" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871"/>
                <joint name="f03_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                <geom name="link04" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                <geom name="collider04" size="0.0015 0.00166667" pos="0.00166667 0 0" quat="0.707107 0 0.707107 0" type="capsule" conaffinity="2" group="3" rgba="0.3 0.6 0.9 0.3"/>
                <site name="segment01" size="0.0002" pos="0.000833333 0 0"/>
                <body name="link05" pos="0.00166667 0 0">
                  <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                  <joint name="f04_beta" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871" axis="0 1 0"/>
                  <joint name="f04_gamma" stiffness="0.677419" armature="1e-07" damping="0.0301971"/>
                  <joint name="f04_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                  <geom name="link05" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                  <body name="link06" pos="0.00166667 0 0">
                    <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                    <joint name="f05_beta" stiffness="0.677419" armature="1e-07" damping="0.0301971" axis="0 1 0"/>
                    <joint name="f05_gamma" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871"/>
                    <joint name="f05_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                    <geom name="link06" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                    <geom name="collider06" size="0.0015 0.00166667" pos="0.00166667 0 0" quat="0.707107 0 0.707107 0" type="capsule" conaffinity="2" group="3" rgba="0.3 0.6 0.9 0.3"/>
                    <site name="segment02" size="0.0002" pos="0.000833333 0 0"/>
                    <body name="link07" pos="0.00166667 0 0">
                      <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                      <joint name="f06_beta" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871" axis="0 1 0"/>
                      <joint name="f06_gamma" stiffness="0.677419" armature="1e-07" damping="0.0301971"/>
                      <joint name="f06_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                      <geom name="link07" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                      <site name="fbg1" size="0.0002" pos="0.000416667 0 0"/>
                      <body name="link08" pos="0.00166667 0 0">
                        <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                        <joint name="f07_beta" stiffness="0.677419" armature="1e-07" damping="0.0301971" axis="0 1 0"/>
                        <joint name="f07_gamma" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871"/>
                        <joint name="f07_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                        <geom name="link08" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                        <geom name="collider08" size="0.0015 0.00166667" pos="0.00166667 0 0" quat="0.707107 0 0.707107 0" type="capsule" conaffinity="2" group="3" rgba="0.3 0.6 0.9 0.3"/>
                        <site name="segment03" size="0.0002" pos="0.000833333 0 0"/>
                        <body name="link09" pos="0.00166667 0 0">
                          <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                          <joint name="f08_beta" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871" axis="0 1 0"/>
                          <joint name="f08_gamma" stiffness="0.677419" armature="1e-07" damping="0.0301971"/>
                          <joint name="f08_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                          <geom name="link09" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                          <body name="link10" pos="0.00166667 0 0">
                            <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                            <joint name="f09_beta" stiffness="0.677419" armature="1e-07" damping="0.0301971" axis="0 1 0"/>
                            <joint name="f09_gamma" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871"/>
                            <joint name="f09_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                            <geom name="link10" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                            <geom name="collider10" size="0.0015 0.00166667" pos="0.00166667 0 0" quat="0.707107 0 0.707107 0" type="capsule" conaffinity="2" group="3" rgba="0.3 0.6 0.9 0.3"/>
                            <site name="segment04" size="0.0002" pos="0.000833333 0 0"/>
                            <body name="link11" pos="0.00166667 0 0">
                              <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                              <joint name="f10_beta" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871" axis="0 1 0"/>
                              <joint name="f10_gamma" stiffness="0.677419" armature="1e-07" damping="0.0301971"/>
                              <joint name="f10_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                              <geom name="link11" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                              <site name="fbg2" size="0.0002" pos="0.00125 0 0"/>
                              <body name="link12" pos="0.00166667 0 0">
                                <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                                <joint name="f11_beta" stiffness="0.677419" armature="1e-07" damping="0.0301971" axis="0 1 0"/>
                                <joint name="f11_gamma" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871"/>
                                <joint name="f11_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                                <geom name="link12" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                                <geom name="collider12" size="0.0015 0.00166667" pos="0.00166667 0 0" quat="0.707107 0 0.707107 0" type="capsule" conaffinity="2" group="3" rgba="0.3 0.6 0.9 0.3"/>
                                <site name="segment05" size="0.0002" pos="0.000833333 0 0"/>
                                <body name="link13" pos="0.00166667 0 0">
                                  <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                                  <joint name="f12_beta" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871" axis="0 1 0"/>
                                  <joint name="f12_gamma" stiffness="0.677419" armature="1e-07" damping="0.0301971"/>
                                  <joint name="f12_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                                  <geom name="link13" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                                  <body name="link14" pos="0.00166667 0 0">
                                    <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                                    <joint name="f13_beta" stiffness="0.677419" armature="1e-07" damping="0.0301971" axis="0 1 0"/>
                                    <joint name="f13_gamma" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871"/>
                                    <joint name="f13_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                                    <geom name="link14" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                                    <geom name="collider14" size="0.0015 0.00166667" pos="0.00166667 0 0" quat="0.707107 0 0.707107 0" type="capsule" conaffinity="2" group="3" rgba="0.3 0.6 0.9 0.3"/>
                                    <site name="segment06" size="0.0002" pos="0.000833333 0 0"/>
                                    <body name="link15" pos="0.00166667 0 0">
                                      <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                                      <joint name="f14_beta" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871" axis="0 1 0"/>
                                      <joint name="f14_gamma" stiffness="0.677419" armature="1e-07" damping="0.0301971"/>
                                      <joint name="f14_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                                      <geom name="link15" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                                      <body name="link16" pos="0.00166667 0 0">
                                        <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                                        <joint name="f15_beta" stiffness="0.677419" armature="1e-07" damping="0.0301971" axis="0 1 0"/>
                                        <joint name="f15_gamma" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871"/>
                                        <joint name="f15_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                                        <geom name="link16" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                                        <geom name="collider16" size="0.0015 0.00166667" pos="0.00166667 0 0" quat="0.707107 0 0.707107 0" type="capsule" conaffinity="2" group="3" rgba="0.3 0.6 0.9 0.3"/>
                                        <site name="segment07" size="0.0002" pos="0.000833333 0 0"/>
                                        <site name="fbg3" size="0.0002" pos="0.000416667 0 0"/>
                                        <body name="link17" pos="0.00166667 0 0">
                                          <inertial pos="0.000833333 0 0" mass="4.61168e-05" diaginertia="5.7646e-11 3.94982e-11 3.94982e-11"/>
                                          <joint name="f16_beta" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871" axis="0 1 0"/>
                                          <joint name="f16_gamma" stiffness="0.677419" armature="1e-07" damping="0.0301971"/>
                                          <joint name="f16_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                                          <geom name="link17" size="0.0015 0.000833333" pos="0.000833333 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                                          <body name="link18" pos="0.00166667 0 0">
                                            <inertial pos="0.000416667 0 0" mass="2.30584e-05" diaginertia="2.8823e-11 1.57459e-11 1.57459e-11"/>
                                            <joint name="f17_beta" stiffness="0.677419" armature="1e-07" damping="0.0301971" axis="0 1 0"/>
                                            <joint name="f17_gamma" solreflimit="0.0001" solimplimit="0.99 0.9999 0.0001" stiffness="0.00243871" range="-0.0236919 0.0236919" armature="1e-07" damping="0.00010871"/>
                                            <joint name="f17_alpha" stiffness="0.248123" armature="1e-07" damping="0.0110605" axis="1 0 0"/>
                                            <geom name="link18" size="0.0015 0.000416667" pos="0.000416667 0 0" quat="0.707107 0 0.707107 0" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.77 0.8 1"/>
                                            <geom name="collider18" size="0.0015 0.000416667" pos="0.000416667 0 0" quat="0.707107 0 0.707107 0" type="capsule" conaffinity="2" group="3" rgba="0.3 0.6 0.9 0.3"/>
                                            <site name="segment08" size="0.0002" pos="0.000833333 0 0"/>
                                            <site name="tip" size="0.0002" pos="0.000833333 0 0"/>
                                            <camera name="tip_camera" quat="-0.5 -0.5 0.5 0.5" pos="0.00283333 0 0" fovy="90"/>
                                            <body name="magnet0" pos="0.00133333 0 0">
                                              <inertial pos="0 0 0" mass="8e-05" diaginertia="1.825e-10 9.79167e-11 9.79167e-11"/>
                                              <geom name="magnet0" size="0.002 0.00049" quat="0.707107 0 0.707107 0" type="cylinder" conaffinity="2" group="1" rgba="0.75 0.1 0.1 1"/>
                                              <site name="magnet0" size="0.0002"/>
                                            </body>
                                            <body name="magnet1" pos="0.00233333 0 0">
                                              <inertial pos="0 0 0" mass="8e-05" diaginertia="1.825e-10 9.79167e-11 9.79167e-11"/>
                                              <geom name="magnet1" size="0.002 0.00049" quat="0.707107 0 0.707107 0" type="cylinder" conaffinity="2" group="1" rgba="0.75 0.1 0.1 1"/>
                                              <site name="magnet1" size="0.0002"/>
                                            </body>
                                          </body>
                                        </body>
                                      </body>
                                    </body>
                                  </body>
                                </body>
                              </body>
                            </body>
                          </body>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
