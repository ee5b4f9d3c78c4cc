<?xml version="1.0" encoding="utf-8"?>
<!-- 4060.b Spaceship by thecali; Adapted by Benedikt Bitterli; Public Domain -->

<scene version="0.5.0" >
	<integrator type="guided_path">
		<boolean name="strictNormals" value="true"/>
		<integer name="maxDepth" value="10"/>
		<integer name="rrDepth" value="10"/>

		<!-- Parameters for the guided path tracer by Vorba et al. [2014] -->
		<!--<integer name="maxDepth" value="40"/>
		<integer name="nImportons" value="300000"/>
		<integer name="nPhotons" value="300000"/>
		<integer name="passes" value="30"/>
		<boolean name="showVisualization" value="false"/>
		<boolean name="useEnvSampler" value="true"/>-->

		<!-- Parameters for our guided path tracer -->
		<string name="budgetType" value="spp"/>
		<float name="budget" value="1023"/>
	</integrator>

	<sensor type="perspective" >
		<float name="fov" value="60" />
		<transform name="toWorld" >
			<matrix value="-0.99069 0.007035 0.135953 -0.519664 9.40074e-010 0.998664 -0.0516768 0.817007 -0.136134 -0.0511957 -0.989367 3.82439 0 0 0 1"/>
		</transform>
		<sampler type="independent">
			<integer name="sampleCount" value="1024"/>
			<integer name="seed" value="1234"/>
		</sampler>
		<film type="hdrfilm" >
			<integer name="width" value="640" />
			<integer name="height" value="360" />
			<boolean name="banner" value="false" />
			<rfilter type="box" />
		</film>
	</sensor>
	<bsdf type="twosided" id="Backdrop" >
		<bsdf type="diffuse" >
			<rgb name="reflectance" value="0.1, 0.1, 0.1"/>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="RoughAluminium" >
		<bsdf type="roughconductor" >
			<float name="alpha" value="0.1" />
			<string name="distribution" value="ggx" />
			<float name="extEta" value="1" />
			<rgb name="specularReflectance" value="0.578596, 0.578596, 0.578596"/>
			<rgb name="eta" value="1.65746, 0.880369, 0.521229"/>
			<rgb name="k" value="9.22387, 6.26952, 4.837"/>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="RoughSteel" >
		<bsdf type="roughconductor" >
			<float name="alpha" value="0.1" />
			<string name="distribution" value="ggx" />
			<float name="extEta" value="1" />
			<rgb name="specularReflectance" value="1, 1, 1"/>
			<rgb name="eta" value="2, 2, 2"/>
			<rgb name="k" value="0, 0, 0"/>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="DarkPlastic" >
		<bsdf type="roughplastic" >
			<float name="alpha" value="0.2" />
			<string name="distribution" value="beckmann" />
			<float name="intIOR" value="1.5" />
			<float name="extIOR" value="1" />
			<boolean name="nonlinear" value="true" />
			<rgb name="diffuseReflectance" value="0.01, 0.01, 0.01"/>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="PinkLeather" >
		<bsdf type="roughplastic" >
			<float name="alpha" value="0.4" />
			<string name="distribution" value="beckmann" />
			<float name="intIOR" value="1.5" />
			<float name="extIOR" value="1" />
			<boolean name="nonlinear" value="true" />
			<rgb name="diffuseReflectance" value="0.256, 0.013, 0.08"/>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="Leather" >
		<bsdf type="roughplastic" >
			<float name="alpha" value="0.4" />
			<string name="distribution" value="beckmann" />
			<float name="intIOR" value="1.5" />
			<float name="extIOR" value="1" />
			<boolean name="nonlinear" value="true" />
			<rgb name="diffuseReflectance" value="0.034, 0.014, 0.008"/>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="RedLeather" >
		<bsdf type="roughplastic" >
			<float name="alpha" value="0.4" />
			<string name="distribution" value="beckmann" />
			<float name="intIOR" value="1.5" />
			<float name="extIOR" value="1" />
			<boolean name="nonlinear" value="true" />
			<rgb name="diffuseReflectance" value="0.163, 0.03, 0.037"/>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="BrightPinkLeather" >
		<bsdf type="roughplastic" >
			<float name="alpha" value="0.4" />
			<string name="distribution" value="beckmann" />
			<float name="intIOR" value="1.5" />
			<float name="extIOR" value="1" />
			<boolean name="nonlinear" value="true" />
			<rgb name="diffuseReflectance" value="0.772, 0.175, 0.262"/>
		</bsdf>
	</bsdf>
	<bsdf type="roughdielectric" id="Glass" >
		<float name="alpha" value="0.01" />
		<string name="distribution" value="ggx" />
		<float name="intIOR" value="1.5" />
		<float name="extIOR" value="1" />
	</bsdf>
	<bsdf type="twosided" id="DarkRubber" >
		<bsdf type="roughplastic" >
			<float name="alpha" value="0.4" />
			<string name="distribution" value="ggx" />
			<float name="intIOR" value="1.5" />
			<float name="extIOR" value="1" />
			<boolean name="nonlinear" value="true" />
			<rgb name="diffuseReflectance" value="0.025, 0.025, 0.025"/>
		</bsdf>
	</bsdf>
	<bsdf type="twosided" id="Black" >
		<bsdf type="diffuse" >
			<rgb name="reflectance" value="0, 0, 0"/>
		</bsdf>
	</bsdf>
	<shape type="obj" >
		<string name="filename" value="models/Mesh050.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Backdrop" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh042.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh044.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="Leather" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh038.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh040.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh072.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh033.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh043.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="Black" />
		<emitter type="area" >
			<rgb name="radiance" value="20, 3, 3"/>
		</emitter>
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh028.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="Leather" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh055.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RedLeather" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh053.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="DarkPlastic" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh036.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RedLeather" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh035.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="PinkLeather" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh031.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RedLeather" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh030.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="PinkLeather" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh027.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh064.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh058.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh029.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="3.88628, 3.77255, 3.43137"/>
		</emitter>
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh080.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="Black" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh067.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh060.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh026.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh047.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh061.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="DarkPlastic" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh063.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="DarkRubber" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh065.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh048.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh066.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh068.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="DarkRubber" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh071.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh046.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh076.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh059.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh057.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh062.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh074.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh075.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh078.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh081.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh034.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh084.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh085.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh073.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh077.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh087.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh052.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh025.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh024.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh086.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh023.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh021.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh039.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh020.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh032.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh019.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh018.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh070.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh016.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh015.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh054.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh013.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh079.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh041.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh012.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh011.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh083.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh010.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh069.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh009.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh007.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh017.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh006.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh037.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh008.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh045.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh005.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh004.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh049.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh082.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh014.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh003.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<boolean name="faceNormals" value="true" />
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh002.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh051.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughSteel" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh001.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="Glass" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh056.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RoughAluminium" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh000.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="BrightPinkLeather" />
	</shape>
	<shape type="obj" >
		<string name="filename" value="models/Mesh022.obj" />
		<transform name="toWorld" >
			<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
		</transform>
		<ref id="RedLeather" />
	</shape>
	<shape type="rectangle" >
		<transform name="toWorld" >
			<matrix value="2.04973 -9.60975e-008 9.60975e-008 0 3.09501e-007 2.7819e-008 -0.636425 5.14472 3.09501e-007 0.636425 2.7819e-008 1.61079 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="9, 9, 10"/>
		</emitter>
	</shape>
	<shape type="rectangle" >
		<transform name="toWorld" >
			<matrix value="2.04973 -9.60975e-008 9.60975e-008 0 3.09501e-007 2.7819e-008 -0.636425 5.14472 3.09501e-007 0.636425 2.7819e-008 -1.61079 0 0 0 1"/>
		</transform>
		<bsdf type="twosided" >
			<bsdf type="diffuse" >
				<rgb name="reflectance" value="0, 0, 0"/>
			</bsdf>
		</bsdf>
		<emitter type="area" >
			<rgb name="radiance" value="9, 9, 10"/>
		</emitter>
	</shape>
	<shape type="rectangle" >
		<transform name="toWorld" >
			<matrix value="39.236 0 0 0 0 -39.236 -3.43012e-006 39.2 0 3.43012e-006 -39.236 -30.208 0 0 0 1"/>
		</transform>
		<ref id="Backdrop" />
	</shape>
	<shape type="sphere" >
		<boolean name="flipNormals" value="true"/>
		<transform name="toWorld" >
			<scale x="100" y="100" z="100"/>
		</transform>
		<emitter type="area" >
			<rgb name="radiance" value="0.3, 0.3, 0.3"/>
		</emitter>
	</shape>
</scene>
