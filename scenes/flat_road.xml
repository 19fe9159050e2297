<?xml version="1.0" encoding="utf-8"?>
<!-- An endless flat asphalt road (reflectance 0.1, a typical dry asphalt at night: 0.07-0.15),
     world z up, the ego camera 1.4 m above it looking +x. Checks where the pattern lands (ROI)
     and the luminance at grazing incidence. -->
<scene version="3.0.0">
    <default name="reflectance" value="0.1"/>
    <shape type="rectangle" id="road.0">
        <transform name="to_world">
            <scale value="2000"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="$reflectance"/></bsdf>
    </shape>
</scene>
