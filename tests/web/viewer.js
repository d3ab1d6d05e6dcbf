// Renders one frame of a .glb for screenshot tests of baked lightmaps.
//
// Query parameters:
//   glb   URL of the .glb (required)
//   w, h  canvas size in CSS pixels (default: the window size); device pixel ratio is forced to 1
//   mode  'basic' (default): every mesh material is replaced by a MeshBasicMaterial that keeps
//         only the base colour (factor, texture, vertex colours), alpha settings and the
//         lightmap, so the picture is a deterministic function of the lightmap. No scene
//         lights, no emission, no AO, no normal maps, no tone mapping.
//         'original': keep GLTFLoader's physically based materials, with no lights.
//         'uv1': a raw shader writes (u, v, mesh number / 255) of the TEXCOORD_1 set, unconverted:
//         which mesh each pixel shows (1 + its index in data-info's `meshes`, 0 = background) and
//         where in the lightmap it reads (v as glTF stores it: 1 - Blender's v).
//         'probe': no glTF scene drawn; a sphere of albedo `albedo` (default 0.8) at `at` (x,y,z in
//         the glTF frame) lit only by a LightProbe from the probes.json beside the .glb (the
//         example's lightProbeAt), times `exposure` (default 1), seen by an orthographic camera
//         looking down -z that the sphere just fills (radius `r`, default 0.05).
//   l1    '0': the example plugin leaves directional lightmaps plain (default: it applies them)
//   normals 'flat': drop every material's normal map
//   pi    '1' (default): in basic mode multiply lightMapIntensity by PI (see below); '0': don't.
//   bg    clear colour as sRGB hex, default 000000
//   exr   a file name beside the .glb: before the render, three's EXRLoader reads it, and
//         data-info's `exr` holds its width, height, the decoded data's type and, per channel,
//         the sum of every texel (row 0 at the bottom, as the loader gives it) and the values at
//         `probe`, a list of "x,y" texels (query probe=x,y;x,y...)
//
// Colour transform in basic mode (three.js r187 shader meshbasic.glsl.js + colorspace_fragment):
//   t      = lightmap texel in [0,1] = sRGB_EOTF(PNG byte / 255) (the plugin tags it sRGB), bilinear filtered
//   albedo = baseColorFactor.rgb (linear) * sRGB_EOTF(baseColorTexture) * COLOR_0 (if used)
//   linear = t * (intensity * PI) * (1/PI) * albedo = t * intensity * albedo      (pi=1)
//          = t * intensity * albedo / PI                                          (pi=0)
//   pixel  = round(255 * sRGB_OETF(clamp(linear, 0, 1)))   [renderer.outputColorSpace = SRGBColorSpace,
//            NoToneMapping; sRGB_OETF(c) = 12.92 c for c <= 0.0031308, else 1.055 c^(1/2.4) - 0.055]
// three.js's MeshBasicMaterial treats a lightmap as irradiance and divides it by PI; pi=1 undoes
// that so that `intensity` is a plain multiplier of the texel (MOZ_lightmap as Hubs used it).
//
// Camera: the first glTF camera (gltf.cameras[0], its aspect reset to w/h), otherwise a
// perspective camera (fov 40 degrees) looking at the centre of the scene's bounding box from
// direction (0.4, 0.6, 1.0), far enough for the bounding sphere to fit.
//
// On completion document.title = 'done' and <body data-info='{...}'> holds a JSON summary
// (three revision, GL renderer, camera used, lightmaps applied, centre pixel from readPixels).

import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { EXRLoader } from 'three/addons/loaders/EXRLoader.js';
import { RadiosityLightmaps, lightProbeAt, loadProbes } from '/examples/three/radiosity_baker.js';

const params = new URLSearchParams( location.search );

function fail( err ) {

	const msg = ( err && ( err.stack || err.message ) ) || String( err );
	document.body.dataset.error = msg;
	document.title = 'error: ' + ( ( err && err.message ) || String( err ) );
	console.error( msg );

}

window.addEventListener( 'error', ( e ) => fail( e.error || e.message ) );
window.addEventListener( 'unhandledrejection', ( e ) => fail( e.reason ) );

function toBasic( material ) {

	const basic = new THREE.MeshBasicMaterial( {
		name: material.name,
		color: material.color ? material.color.clone() : new THREE.Color( 1, 1, 1 ),
		map: material.map || null,
		vertexColors: material.vertexColors,
		lightMap: material.lightMap || null,
		lightMapIntensity: ( material.lightMapIntensity !== undefined ? material.lightMapIntensity : 1 )
			* ( params.get( 'pi' ) === '0' ? 1 : Math.PI ),
		alphaMap: material.alphaMap || null,
		transparent: material.transparent,
		opacity: material.opacity,
		alphaTest: material.alphaTest,
		side: material.side,
		fog: false,
	} );
	basic.userData = material.userData;
	return basic;

}

function uvPass( meshNumber ) {

	return new THREE.RawShaderMaterial( {
		glslVersion: THREE.GLSL3,
		uniforms: { id: { value: meshNumber / 255 } },
		vertexShader: `precision highp float;
			uniform mat4 modelViewMatrix; uniform mat4 projectionMatrix;
			in vec3 position; in vec2 uv1; out vec2 vUv;
			void main() { vUv = uv1; gl_Position = projectionMatrix * modelViewMatrix * vec4( position, 1.0 ); }`,
		fragmentShader: `precision highp float;
			uniform float id; in vec2 vUv; out vec4 colour;
			void main() { colour = vec4( vUv, id, 1.0 ); }`,
	} );

}

function autoCamera( scene, aspect ) {

	const box = new THREE.Box3().setFromObject( scene );
	const camera = new THREE.PerspectiveCamera( 40, aspect, 0.01, 1000 );
	if ( box.isEmpty() ) {

		camera.position.set( 0, 0, 5 );
		return camera;

	}

	const sphere = box.getBoundingSphere( new THREE.Sphere() );
	const radius = Math.max( sphere.radius, 1e-3 );
	const halfFov = THREE.MathUtils.degToRad( Math.min( camera.fov, camera.fov * aspect ) ) / 2;
	const distance = radius / Math.sin( halfFov ) * 1.05;
	const dir = new THREE.Vector3( 0.4, 0.6, 1.0 ).normalize();
	camera.position.copy( sphere.center ).addScaledVector( dir, distance );
	camera.near = Math.max( distance - radius * 2, distance / 1000 );
	camera.far = distance + radius * 2;
	camera.lookAt( sphere.center );
	camera.updateProjectionMatrix();
	return camera;

}

async function readExr( url ) {

	const loader = new EXRLoader();
	loader.setDataType( THREE.FloatType );
	const texture = await loader.loadAsync( url );
	const { width, height, data } = texture.image;
	const channels = data.length / ( width * height );
	const sums = new Array( channels ).fill( 0 );
	for ( let i = 0; i < data.length; i ++ ) sums[ i % channels ] += data[ i ];
	const probes = ( params.get( 'probe' ) || '' ).split( ';' ).filter( Boolean ).map( ( p ) => {

		const [ x, y ] = p.split( ',' ).map( Number );
		const k = ( y * width + x ) * channels;
		return Array.from( data.slice( k, k + 3 ) );

	} );
	return { width, height, type: data.constructor.name, channels, sums, probes };

}

async function main() {

	const url = params.get( 'glb' );
	if ( ! url ) throw new Error( 'missing ?glb=<url>' );
	const exr = params.get( 'exr' ) ? await readExr( url.replace( /[^/]*$/, '' ) + params.get( 'exr' ) ) : null;
	const width = parseInt( params.get( 'w' ) || window.innerWidth, 10 );
	const height = parseInt( params.get( 'h' ) || window.innerHeight, 10 );
	const mode = params.get( 'mode' ) || 'basic';

	const renderer = new THREE.WebGLRenderer( { antialias: false, preserveDrawingBuffer: true } );
	renderer.setPixelRatio( 1 );
	renderer.setSize( width, height );
	renderer.outputColorSpace = THREE.SRGBColorSpace; // the default, stated for the record
	renderer.toneMapping = THREE.NoToneMapping;
	renderer.setClearColor( new THREE.Color( '#' + ( params.get( 'bg' ) || '000000' ) ), 1 );
	document.body.appendChild( renderer.domElement );

	if ( mode === 'probe' ) return probeScene( renderer, url, width, height, exr );

	const plugins = [];
	const loader = new GLTFLoader();
	loader.register( ( parser ) => {

		const plugin = new RadiosityLightmaps( parser, { directional: params.get( 'l1' ) !== '0' } );
		plugins.push( plugin );
		return plugin;

	} );
	const gltf = await loader.loadAsync( url );
	const scene = gltf.scene;
	if ( params.get( 'normals' ) === 'flat' ) {

		scene.traverse( ( obj ) => {

			if ( ! obj.isMesh ) return;
			for ( const m of Array.isArray( obj.material ) ? obj.material : [ obj.material ] ) {

				m.normalMap = null;
				m.needsUpdate = true;

			}

		} );

	}

	const meshes = [];
	scene.traverse( ( obj ) => {

		if ( ! obj.isMesh ) return;
		meshes.push( obj.name );
		if ( mode === 'uv1' ) {

			obj.material = uvPass( meshes.length );

		} else if ( mode === 'basic' ) {

			obj.material = Array.isArray( obj.material ) ? obj.material.map( toBasic ) : toBasic( obj.material );

		}

	} );

	const aspect = width / height;
	let camera = gltf.cameras && gltf.cameras.length ? gltf.cameras[ 0 ] : null;
	const cameraSource = camera ? 'gltf' : 'auto';
	if ( camera ) {

		if ( camera.isPerspectiveCamera ) {

			camera.aspect = aspect;
			camera.updateProjectionMatrix();

		}

	} else {

		camera = autoCamera( scene, aspect );

	}

	finish( renderer, scene, camera, width, height, { mode, camera: cameraSource, meshes,
		lightmaps: plugins.flatMap( ( p ) => p.applied ), exr } );

}

async function probeScene( renderer, url, width, height, exr ) {

	const probes = await loadProbes( url.replace( /[^/]*$/, '' ) + 'probes.json' );
	const at = new THREE.Vector3( ...( params.get( 'at' ) || '0,0,0' ).split( ',' ).map( Number ) );
	const r = parseFloat( params.get( 'r' ) || '0.05' );
	const scene = new THREE.Scene();
	const albedo = parseFloat( params.get( 'albedo' ) || '0.8' );
	const sphere = new THREE.Mesh( new THREE.SphereGeometry( r, 128, 64 ),
		new THREE.MeshLambertMaterial( { color: new THREE.Color( albedo, albedo, albedo ) } ) );
	sphere.position.copy( at );
	scene.add( sphere );
	const probe = lightProbeAt( probes, at );
	probe.intensity = parseFloat( params.get( 'exposure' ) || '1' );
	scene.add( probe );
	const aspect = width / height;
	const camera = new THREE.OrthographicCamera( - r * aspect, r * aspect, r, - r, r, 3 * r );
	camera.position.set( at.x, at.y, at.z + 2 * r );
	camera.lookAt( at );
	finish( renderer, scene, camera, width, height, { mode: 'probe', count: probes.count,
		sh: probe.sh.coefficients.map( ( c ) => c.toArray() ), exr } );

}

function finish( renderer, scene, camera, width, height, extra ) {

	renderer.render( scene, camera );

	const gl = renderer.getContext();
	const px = new Uint8Array( 4 );
	gl.readPixels( width >> 1, height >> 1, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px );
	const dbg = gl.getExtension( 'WEBGL_debug_renderer_info' );
	const info = {
		three: THREE.REVISION,
		gl: dbg ? gl.getParameter( dbg.UNMASKED_RENDERER_WEBGL ) : gl.getParameter( gl.RENDERER ),
		width,
		height,
		centerPixel: Array.from( px ),
		...extra,
	};
	document.body.dataset.info = JSON.stringify( info );

	// wait until the frame has been presented before saying 'done'
	requestAnimationFrame( () => requestAnimationFrame( () => {

		document.title = 'done';

	} ) );

}

main().catch( fail );
