<?xml version="1.0"?>
<!-- orbit-companion: brushless outrunner for the orbit_trainer airframe (our own figures). -->
<electric_engine name="orbit_motor">
  <power unit="WATTS"> 500.0 </power>
</electric_engine>
