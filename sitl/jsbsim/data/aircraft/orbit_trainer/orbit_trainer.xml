<?xml version="1.0"?>
<!--
  orbit_trainer: a small electric fixed wing written for orbit-companion's SITL (MIT, our own
  figures, not derived from any other model). 2.5 kg, 2.0 m span, 0.36 m^2 wing (AR 11),
  stall about 10 m/s (CLmax 1.15), cruise 15-25 m/s, 500 W motor on a 12x8 propeller.
  Positive elevator (trailing edge down) pitches the nose down; positive aileron rolls right;
  positive rudder yaws left (JSBSim's usual signs).
-->
<fdm_config name="orbit_trainer" version="2.0" release="BETA">
  <fileheader>
    <author>orbit-companion</author>
    <description>Small electric fixed-wing UAV for SITL</description>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.36 </wingarea>
    <wingspan unit="M"> 2.0 </wingspan>
    <chord unit="M"> 0.18 </chord>
    <htailarea unit="M2"> 0.06 </htailarea>
    <htailarm unit="M"> 0.75 </htailarm>
    <vtailarea unit="M2"> 0.03 </vtailarea>
    <vtailarm unit="M"> 0.75 </vtailarm>
    <location name="AERORP" unit="M"> <x> 0.30 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0.10 </x> <y> 0 </y> <z> 0.05 </z> </location>
    <location name="VRP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2"> 0.22 </ixx>
    <iyy unit="KG*M2"> 0.16 </iyy>
    <izz unit="KG*M2"> 0.36 </izz>
    <ixz unit="KG*M2"> 0.0 </ixz>
    <emptywt unit="KG"> 2.5 </emptywt>
    <location name="CG" unit="M"> <x> 0.30 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <ground_reactions>
    <contact type="BOGEY" name="BELLY">
      <location unit="M"> <x> 0.30 </x> <y> 0 </y> <z> -0.12 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.05 </rolling_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 200 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
  </ground_reactions>

  <propulsion>
    <engine file="orbit_motor">
      <feed> 0 </feed>
      <thruster file="orbit_prop">
        <sense> 1 </sense>
        <location unit="M"> <x> 0.0 </x> <y> 0 </y> <z> 0 </z> </location>
        <orient unit="DEG"> <pitch> 0 </pitch> <roll> 0 </roll> <yaw> 0 </yaw> </orient>
      </thruster>
    </engine>
    <tank type="FUEL">
      <location unit="M"> <x> 0.30 </x> <y> 0 </y> <z> 0 </z> </location>
      <capacity unit="LBS"> 0.001 </capacity>
      <contents unit="LBS"> 0.001 </contents>
    </tank>
  </propulsion>

  <system file="orbit_fcs"/>

  <aerodynamics>
    <axis name="LIFT">
      <function name="aero/force/CL_alpha">
        <description>Lift due to alpha, with a soft stall</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <table>
            <independentVar lookup="row">aero/alpha-rad</independentVar>
            <tableData>
              -0.50  -0.60
              -0.20  -0.70
               0.00   0.30
               0.10   0.80
               0.15   1.05
               0.18   1.15
               0.22   1.05
               0.30   0.85
               0.60   0.70
               1.20   0.30
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/force/CL_de">
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/elevator-pos-rad</property>
          <value> -0.30 </value>
        </product>
      </function>
      <function name="aero/force/CL_q">
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/ci2vel</property>
          <property>velocities/q-aero-rad_sec</property>
          <value> 6.0 </value>
        </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/force/CD">
        <description>CD0 + k CL^2 (k = 1/(pi e AR), e = 0.8) + sideslip and stall drag</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <value> 0.030 </value>
            <product>
              <value> 0.036 </value>
              <property>aero/force/CL_alpha</property>
              <property>aero/force/CL_alpha</property>
              <quotient>
                <value> 1.0 </value>
                <max>
                  <product>
                    <property>aero/qbar-psf</property>
                    <property>aero/qbar-psf</property>
                    <property>metrics/Sw-sqft</property>
                    <property>metrics/Sw-sqft</property>
                  </product>
                  <value> 1e-6 </value>
                </max>
              </quotient>
            </product>
            <product>
              <value> 0.3 </value>
              <abs><property>aero/beta-rad</property></abs>
            </product>
            <table>
              <independentVar lookup="row">aero/alpha-rad</independentVar>
              <tableData>
                -0.30  0.10
                -0.18  0.00
                 0.18  0.00
                 0.30  0.15
                 0.80  0.80
                 1.50  1.20
              </tableData>
            </table>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/CY_beta">
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/beta-rad</property>
          <value> -0.40 </value>
        </product>
      </function>
      <function name="aero/force/CY_dr">
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/rudder-pos-rad</property>
          <value> 0.12 </value>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/Cl">
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <sum>
            <product> <property>aero/beta-rad</property> <value> -0.06 </value> </product>
            <product> <property>aero/bi2vel</property> <property>velocities/p-aero-rad_sec</property> <value> -0.50 </value> </product>
            <product> <property>aero/bi2vel</property> <property>velocities/r-aero-rad_sec</property> <value> 0.12 </value> </product>
            <product> <property>fcs/left-aileron-pos-rad</property> <value> 0.18 </value> </product>
            <product> <property>fcs/rudder-pos-rad</property> <value> 0.004 </value> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/Cm">
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <sum>
            <value> 0.03 </value>
            <product> <property>aero/alpha-rad</property> <value> -0.70 </value> </product>
            <product> <property>aero/ci2vel</property> <property>velocities/q-aero-rad_sec</property> <value> -14.0 </value> </product>
            <product> <property>aero/ci2vel</property> <property>aero/alphadot-rad_sec</property> <value> -4.0 </value> </product>
            <product> <property>fcs/elevator-pos-rad</property> <value> -1.10 </value> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/Cn">
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <sum>
            <product> <property>aero/beta-rad</property> <value> 0.07 </value> </product>
            <product> <property>aero/bi2vel</property> <property>velocities/r-aero-rad_sec</property> <value> -0.12 </value> </product>
            <product> <property>aero/bi2vel</property> <property>velocities/p-aero-rad_sec</property> <value> -0.04 </value> </product>
            <product> <property>fcs/left-aileron-pos-rad</property> <value> -0.005 </value> </product>
            <product> <property>fcs/rudder-pos-rad</property> <value> -0.05 </value> </product>
          </sum>
        </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
