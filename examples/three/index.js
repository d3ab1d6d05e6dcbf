// The example page: a Radiosity Baker export with its lightmaps and probes (index.html).
// Sets document.title to 'done' after the first frame (or 'error: ...'), and data-info on
// <body> to what it loaded, so a test can check that the page still works.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { RadiosityLightmaps, lightProbeAt, loadProbes } from './radiosity_baker.js';

const dir = new URLSearchParams( location.search ).get( 'dir' ) || './';

async function main() {

	const renderer = new THREE.WebGLRenderer( { antialias: true } );
	renderer.setSize( innerWidth, innerHeight );
	renderer.autoClear = false; // two passes: the baked scene, then what the probes light
	document.body.appendChild( renderer.domElement );

	const loader = new GLTFLoader();
	const plugins = [];
	loader.register( ( parser ) => {

		const p = new RadiosityLightmaps( parser );
		plugins.push( p );
		return p;

	} );
	const gltf = await loader.loadAsync( dir + 'scene.glb' );
	const scene = gltf.scene;

	const box = new THREE.Box3().setFromObject( scene );
	const centre = box.getCenter( new THREE.Vector3() );
	const size = box.getSize( new THREE.Vector3() ).length();
	const camera = gltf.cameras[ 0 ] || new THREE.PerspectiveCamera( 40, 1, size / 1000, size * 10 );
	if ( ! gltf.cameras[ 0 ] ) camera.position.copy( centre ).add( new THREE.Vector3( 0, 0, size ) );
	camera.aspect = innerWidth / innerHeight;
	camera.updateProjectionMatrix();
	const controls = new OrbitControls( camera, renderer.domElement );
	controls.target.copy( centre );

	// probes are optional: an export without them has no probes.json. A LightProbe lights
	// everything in its scene, and the baked surfaces have their light already: the ball and
	// its probe are a scene of their own, drawn over the first with its depth
	const moving = new THREE.Scene();
	let probes = null;
	const probe = new THREE.LightProbe();
	const ball = new THREE.Mesh( new THREE.SphereGeometry( 1, 48, 24 ), new THREE.MeshLambertMaterial( { color: 0xcccccc } ) );
	const reply = await fetch( dir + 'probes.json', { method: 'HEAD' } );
	if ( reply.ok ) {

		probes = await loadProbes( dir + 'probes.json' );
		const lo = new THREE.Vector3( Infinity, Infinity, Infinity ), hi = lo.clone().negate();
		for ( let i = 0; i < probes.count; i ++ ) {

			const p = new THREE.Vector3().fromArray( probes.positions, 3 * i );
			lo.min( p );
			hi.max( p );

		}

		ball.userData.middle = lo.clone().add( hi ).multiplyScalar( 0.5 );
		ball.userData.radius = Math.max( hi.distanceTo( lo ) / 4, 1e-3 );
		ball.scale.setScalar( ball.userData.radius / 4 );
		moving.add( ball, probe );

	}

	let frames = 0;
	renderer.setAnimationLoop( ( ms ) => {

		if ( probes ) {

			const t = ms / 1000;
			const { middle, radius } = ball.userData;
			ball.position.set( middle.x + radius * Math.cos( t ), middle.y, middle.z + radius * Math.sin( t ) );
			lightProbeAt( probes, ball.position, 4, probe ); // the light where the ball is now

		}

		controls.update();
		renderer.clear();
		renderer.render( scene, camera );
		renderer.render( moving, camera );
		if ( ++ frames === 2 ) {

			document.body.dataset.info = JSON.stringify( {
				lightmaps: plugins.flatMap( ( p ) => p.applied ), probes: probes ? probes.count : 0,
				probeLight: probe.sh.coefficients[ 0 ].toArray(),
			} );
			document.title = 'done';

		}

	} );

}

main().catch( ( err ) => {

	document.body.dataset.error = String( err && err.stack || err );
	document.title = 'error: ' + ( err && err.message || err );

} );
