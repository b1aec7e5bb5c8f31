<?xml version="1.0"?>
<!-- orbit-companion: servos of the orbit_trainer. Normalised commands (-1..1) from the Python
     inner loops become surface angles through a first-order servo lag (about 50 ms). -->
<system name="orbit_fcs">
  <channel name="Pitch">
    <summer name="fcs/pitch-trim-sum">
      <input>fcs/elevator-cmd-norm</input>
      <input>fcs/pitch-trim-cmd-norm</input>
      <clipto> <min> -1 </min> <max> 1 </max> </clipto>
    </summer>
    <lag_filter name="fcs/elevator-servo">
      <input>fcs/pitch-trim-sum</input>
      <c1> 20 </c1>
    </lag_filter>
    <pure_gain name="fcs/elevator-angle">
      <input>fcs/elevator-servo</input>
      <gain> 0.35 </gain>
      <output>fcs/elevator-pos-rad</output>
    </pure_gain>
  </channel>
  <channel name="Roll">
    <summer name="fcs/roll-trim-sum">
      <input>fcs/aileron-cmd-norm</input>
      <input>fcs/roll-trim-cmd-norm</input>
      <clipto> <min> -1 </min> <max> 1 </max> </clipto>
    </summer>
    <lag_filter name="fcs/aileron-servo">
      <input>fcs/roll-trim-sum</input>
      <c1> 20 </c1>
    </lag_filter>
    <pure_gain name="fcs/aileron-angle">
      <input>fcs/aileron-servo</input>
      <gain> 0.35 </gain>
      <output>fcs/left-aileron-pos-rad</output>
    </pure_gain>
  </channel>
  <channel name="Yaw">
    <summer name="fcs/yaw-trim-sum">
      <input>fcs/rudder-cmd-norm</input>
      <input>fcs/yaw-trim-cmd-norm</input>
      <clipto> <min> -1 </min> <max> 1 </max> </clipto>
    </summer>
    <lag_filter name="fcs/rudder-servo">
      <input>fcs/yaw-trim-sum</input>
      <c1> 20 </c1>
    </lag_filter>
    <pure_gain name="fcs/rudder-angle">
      <input>fcs/rudder-servo</input>
      <gain> 0.35 </gain>
      <output>fcs/rudder-pos-rad</output>
    </pure_gain>
  </channel>
</system>
