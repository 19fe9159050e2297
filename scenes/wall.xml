<?xml version="1.0" encoding="utf-8"?>
<!-- A white Lambertian wall facing the ego camera (world: metres, z up; camera at x = 0 looking +x).
     Reflectance 0.8 (white paint). Set the distance with: ledsim render scenes/wall.xml -D distance=20
     Used to check photometry (inverse-square law) and the projected cell size d * tan(cell). -->
<scene version="3.0.0">
    <default name="distance" value="10"/>
    <default name="reflectance" value="0.8"/>
    <shape type="rectangle" id="wall.0">
        <transform name="to_world">
            <scale x="100" y="200"/>      <!-- 200 m tall, 400 m wide: fills any view -->
            <rotate y="1" angle="-90"/>   <!-- normal -x, toward the camera -->
            <translate x="$distance" y="0" z="0"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="$reflectance"/></bsdf>
    </shape>
</scene>
