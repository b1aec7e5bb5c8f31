<?xml version="1.0"?>
<!-- orbit-companion: a generic 12x8 two-blade propeller. Coefficients are a smooth fit of our
     own (CT falls linearly to zero near J = 0.78, CP a gentle parabola), not measured data. -->
<propeller name="orbit_prop">
  <ixx unit="KG*M2"> 0.001 </ixx>
  <diameter unit="IN"> 12 </diameter>
  <numblades> 2 </numblades>
  <gearratio> 1.0 </gearratio>
  <table name="C_THRUST" type="internal">
    <tableData>
      0.00   0.110
      0.20   0.095
      0.40   0.072
      0.60   0.040
      0.78   0.000
      1.00  -0.050
      1.40  -0.150
    </tableData>
  </table>
  <table name="C_POWER" type="internal">
    <tableData>
      0.00   0.048
      0.20   0.049
      0.40   0.046
      0.60   0.036
      0.80   0.018
      1.00  -0.008
      1.40  -0.060
    </tableData>
  </table>
</propeller>
