<?xml version="1.0" encoding="utf-8"?>

<scene version="0.5.0" >
	<integrator type="path" >
		<integer name="maxDepth" value="65" />
	</integrator>
	<sensor type="perspective" >
		<float name="fov" value="70" />
		<transform name="toWorld" >
			<matrix value="-0.435524 -4.21474e-008 -0.900177 6.91182 -8.15734e-015 1 -4.68212e-008 1.65163 0.900177 -2.03917e-008 -0.435523 2.55414 0 0 0 1"/>
		</transform>
		<sampler type="independent" >
			<integer name="sampleCount" value="256" />
		</sampler>
		<film type="hdrfilm" >
			<integer name="width" value="1280" />
			<integer name="height" value="720" />
			<string name="fileFormat" value="openexr" />
			<string name="pixelFormat" value="rgb" />
			<boolean name="banner" value="false" />
			<rfilter name="rfilter" type="tent" />
			<boolean name="high_quality_edges" value="true" />
		</film>
	</sensor>
	<bsdf type="dielectric" id="Glass" >
		<float name="intIOR" value="1.5" />
		<float name="extIOR" value="1" />
	</bsdf>
	<bsdf type="twosided" id="Wood" >
		<bsdf type="roughplastic" >
			<float name="alpha" value="0.1" />
			<string name="distribution" value="ggx" />
			<float name="intIOR" value="1.5" />
			<float name="extIOR" value="1" />
			<boolean name="nonlinear" value="true" />
			<texture name="diffuseReflectance" type="bitmap" >
				<string name="filename" value="textures/wood5.jpg" />
				<string name="filterType" value="bilinear" />
			</texture>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="FloorTiles" >
		<bsdf type="roughplastic" >
			<float name="alpha" value="0.01" />
			<string name="distribution" value="ggx" />
			<float name="intIOR" value="1.5" />
			<float name="extIOR" value="1" />
			<boolean name="nonlinear" value="true" />
			<texture name="diffuseReflectance" type="bitmap" >
				<string name="filename" value="textures/Tiles.jpg" />
				<string name="filterType" value="bilinear" />
			</texture>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="Wall" >
		<bsdf type="diffuse" >
			<rgb name="reflectance" value="0.893289, 0.893289, 0.893289"/>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="Wallpaper" >
		<bsdf type="diffuse" >
			<texture name="reflectance" type="bitmap" >
				<string name="filename" value="textures/Wallpaper.jpg" />
				<string name="filterType" value="bilinear" />
			</texture>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="SpotHolder" >
		<bsdf type="diffuse" >
			<rgb name="reflectance" value="1, 1, 1"/>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="Metal" >
		<bsdf type="roughconductor" >
			<float name="alpha" value="0.1" />
			<string name="distribution" value="ggx" />
			<rgb name="specularReflectance" value="1, 1, 1"/>
			<rgb name="eta" value="1.65746, 0.880369, 0.521229"/>
			<rgb name="k" value="9.22387, 6.26952, 4.837"/>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="Chrome" >
		<bsdf type="roughconductor" >
			<float name="alpha" value="0.1" />
			<string name="distribution" value="ggx" />
			<rgb name="specularReflectance" value="1, 1, 1"/>
			<rgb name="eta" value="4.36968, 2.9167, 1.6547"/>
			<rgb name="k" value="5.20643, 4.23136, 3.75495"/>
		</bsdf>
	</bsdf>
	<shape type="obj" >
		<string name="filename" value="models/Mesh008.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="SpotHolder" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh004.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="SpotHolder" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh003.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="SpotHolder" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh006.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="SpotHolder" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh012.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Wall" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh013.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="SpotHolder" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh010.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Chrome" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh015.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Chrome" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh002.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Chrome" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh007.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Chrome" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh005.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Metal" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh016.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Wood" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh017.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Wood" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh018.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Wallpaper" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh011.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="FloorTiles" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh014.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Glass" />
		<!--
		<medium type="homogeneous" name="interior" >
			<rgb name="sigmaS" value="0, 0, 0"/>
			<rgb name="sigmaA" value="0.5, 0.2, 0.4"/>
		</medium>
		-->
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh001.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Wood" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh000.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Wall" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh009.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Wall" />
	</shape>
	<shape type="disk" >
		<transform name="toWorld" >
			<matrix value="0.104916 1.58419e-008 -1.58419e-008 1.80703 -1.58419e-008 4.58603e-009 -0.104916 5.61029 -1.58419e-008 0.104916 4.58603e-009 1.498 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="1.5, 1.5, 1.5"/>
		</emitter>
	</shape>
	<shape type="disk" >
		<transform name="toWorld" >
			<matrix value="0.104916 1.58418e-008 -1.58418e-008 -1.5106 -1.58418e-008 4.58601e-009 -0.104916 5.61029 -1.58418e-008 0.104916 4.58601e-009 1.498 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="1.5, 1.5, 1.5"/>
		</emitter>
	</shape>
	<shape type="disk" >
		<transform name="toWorld" >
			<matrix value="0.104916 1.58418e-008 -1.58418e-008 -4.82824 -1.58418e-008 4.58601e-009 -0.104916 5.61029 -1.58418e-008 0.104916 4.58601e-009 1.498 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="1.5, 1.5, 1.5"/>
		</emitter>
	</shape>
	<shape type="disk" >
		<transform name="toWorld" >
			<matrix value="0.104916 1.58419e-008 -1.58419e-008 -8.14588 -1.58419e-008 4.58602e-009 -0.104916 5.61029 -1.58419e-008 0.104916 4.58602e-009 1.498 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="1.5, 1.5, 1.5"/>
		</emitter>
	</shape>
	<shape type="disk" >
		<transform name="toWorld" >
			<matrix value="0.104919 1.58423e-008 -1.58423e-008 -11.4635 -1.58423e-008 4.58614e-009 -0.104919 5.61029 -1.58423e-008 0.104919 4.58614e-009 1.498 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="1.5, 1.5, 1.5"/>
		</emitter>
	</shape>
	<shape type="rectangle" >
		<transform name="toWorld" >
			<matrix value="1.30958e-016 -0.0685401 3.40667e-009 -4.9271 -0.0685399 1.79518e-017 4.10688e-010 5.54197 2.99597e-009 3.40667e-009 0.00939546 -2.99324 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="1.5, 1.5, 1.5"/>
		</emitter>
	</shape>
	<shape type="rectangle" >
		<transform name="toWorld" >
			<matrix value="1.30958e-016 -0.06854 3.40667e-009 -2.3423 -0.06854 1.79518e-017 4.10688e-010 3.96917 2.99598e-009 3.40667e-009 0.00939546 -2.99324 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="1.5, 1.5, 1.5"/>
		</emitter>
	</shape>
	<shape type="rectangle" >
		<transform name="toWorld" >
			<matrix value="1.30958e-016 -0.06854 3.40667e-009 0.09953 -0.06854 1.79518e-017 4.10689e-010 2.52079 2.99598e-009 3.40667e-009 0.00939546 -2.99324 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="1.5, 1.5, 1.5"/>
		</emitter>
	</shape>
	<shape type="rectangle" >
		<transform name="toWorld" >
			<matrix value="1.30958e-016 -0.0685395 3.40664e-009 2.55064 -0.06854 1.79516e-017 4.10686e-010 1.10026 2.99598e-009 3.40664e-009 0.00939539 -2.99324 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="1.5, 1.5, 1.5"/>
		</emitter>
	</shape>
	<shape type="rectangle" >
		<transform name="toWorld" >
			<matrix value="2.05978e-008 6.49687 1.11201e-006 -6.58052 1.45785 2.67642e-007 -6.12294 9.92717 -0.471223 1.11201e-006 -18.9429 3.8854 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="1.59891, 1.59891, 1.59891"/>
		</emitter>
	</shape>
	<shape type="rectangle" >
		<transform name="toWorld" >
			<matrix value="3.23149 0 0 -2.39589 0 -2.5596 -8.34984e-007 2.51811 0 8.34984e-007 -16.5426 3.44375 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="4.575, 3.59076, 1.54977"/>
		</emitter>
	</shape>
	<shape type="rectangle" >
		<transform name="toWorld" >
			<matrix value="-6.35813e-008 3.12106e-007 7.14016 -14.0938 -6.35813e-008 2.45439 -1.07285e-007 2.53529 1.45457 1.07285e-007 3.12106e-007 1.54359 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="4.575, 3.59076, 1.54977"/>
		</emitter>
	</shape>
	<shape type="rectangle" >
		<transform name="toWorld" >
			<matrix value="6.69709e-008 3.18081 -1.39037e-007 -1.43362 -2.31343e-007 4.26043e-007 9.74673 -2.85631 -1.53212 1.39037e-007 -1.47171e-006 -1.32134 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="3.26581, 3.26581, 3.26581"/>
		</emitter>
	</shape>
</scene>
