// Radiosity Baker's exports in three.js: lightmaps, directional lightmaps and light probes.
//
//   import { RadiosityLightmaps, loadProbes, lightProbeAt } from './radiosity_baker.js';
//   loader.register( ( parser ) => new RadiosityLightmaps( parser ) );   // a GLTFLoader plugin
//   const probes = await loadProbes( 'probes.json' );
//   scene.add( lightProbeAt( probes, movingObject.position ) );            // re-pick as it moves
//
// RadiosityLightmaps reads the three material extensions the export writes:
//   MOZ_lightmap                 the lightmap: material.lightMap on its UV set, lightMapIntensity
//   RADIOSITY_lightmap_l1        three textures, the L1 / L0 ratio along glTF's x, y, z
//   RADIOSITY_lightmap_dominant  one texture, a dominant direction + 1/2 (rgb), rebalancing (a)
// and, for the last two, makes the material turn its lightmap with the per-pixel normal (a
// normal map's): with n' that normal and n the surface's own, both in world space,
//   L1:        light = L0 * max( dot( n, n' ) + r . n' - ( r . n ) dot( n, n' ), 0 ),  r = L1 / L0
//   dominant:  light = L0 * ( dot( n', d - 0.5 ) + 0.5 ) / max( w, 1e-4 )
// (docs/DIRECTIONAL.md). r's part along n, which the bake leaves at zero and 8 bits do not, is
// taken out. Works with any material three lights (MeshStandardMaterial, MeshLambertMaterial...).
//
// Probes: probes.json and probes.bin beside it hold L2 spherical harmonics of the incoming
// radiance per probe in three's own basis and order (docs/PROBES.md); lightProbeAt blends
// the nearest valid probes by inverse squared distance, as the extension's preview does.

import { LightProbe, ShaderChunk, SRGBColorSpace, Vector3 } from 'three';

const L1 = 'RADIOSITY_lightmap_l1';
const DOMINANT = 'RADIOSITY_lightmap_dominant';

const L1_GLSL = /* glsl */`
	{
		vec3 radiosityN = normalize( ( vec4( geometryNormal, 0.0 ) * viewMatrix ).xyz );
		vec3 radiosityG = normalize( ( vec4( nonPerturbedNormal, 0.0 ) * viewMatrix ).xyz );
		vec3 rx = ( texture2D( radiosityL1x, vLightMapUv ).rgb - 0.5 ) * ( 2.0 * radiosityL1Range );
		vec3 ry = ( texture2D( radiosityL1y, vLightMapUv ).rgb - 0.5 ) * ( 2.0 * radiosityL1Range );
		vec3 rz = ( texture2D( radiosityL1z, vLightMapUv ).rgb - 0.5 ) * ( 2.0 * radiosityL1Range );
		float cosine = dot( radiosityG, radiosityN );
		vec3 along = rx * radiosityG.x + ry * radiosityG.y + rz * radiosityG.z;
		vec3 slope = rx * radiosityN.x + ry * radiosityN.y + rz * radiosityN.z - along * cosine;
		lightMapIrradiance *= max( vec3( cosine ) + slope, 0.0 );
	}
	irradiance += lightMapIrradiance;`;

const DOMINANT_GLSL = /* glsl */`
	{
		vec3 radiosityN = normalize( ( vec4( geometryNormal, 0.0 ) * viewMatrix ).xyz );
		vec4 radiosityD = texture2D( radiosityDominant, vLightMapUv );
		lightMapIrradiance *= ( dot( radiosityN, radiosityD.xyz - 0.5 ) + 0.5 ) / max( radiosityD.w, 1e-4 );
	}
	irradiance += lightMapIrradiance;`;

// three's own chunk, its lightmap line replaced (so environment maps keep working)
const LINE = 'irradiance += lightMapIrradiance;';
const L1_CHUNK = ShaderChunk.lights_fragment_maps.replace( LINE, L1_GLSL );
const DOMINANT_CHUNK = ShaderChunk.lights_fragment_maps.replace( LINE, DOMINANT_GLSL );

// Make material's lightmap directional. info: { kind: 'l1', textures: [ x, y, z ], range }
// or { kind: 'dominant', textures: [ d ] }, the textures on the lightmap's UV set.
export function makeDirectional( material, info ) {

	material.userData.radiosityDirectional = info;
	material.onBeforeCompile = ( shader ) => {

		const names = info.kind === 'l1' ? [ 'radiosityL1x', 'radiosityL1y', 'radiosityL1z' ] : [ 'radiosityDominant' ];
		names.forEach( ( name, i ) => {

			shader.uniforms[ name ] = { value: info.textures[ i ] };

		} );
		let head = names.map( ( n ) => `uniform sampler2D ${n};\n` ).join( '' );
		if ( info.kind === 'l1' ) {

			shader.uniforms.radiosityL1Range = { value: info.range };
			head += 'uniform float radiosityL1Range;\n';

		}

		const body = shader.fragmentShader.replace( '#include <lights_fragment_maps>',
			( info.kind === 'l1' ? L1_CHUNK : DOMINANT_CHUNK ) );
		if ( body === shader.fragmentShader ) throw new Error( 'this material has no lights_fragment_maps chunk' );
		shader.fragmentShader = head + body;

	};

	material.customProgramCacheKey = () => 'radiosity-' + info.kind;
	material.needsUpdate = true;

}

export class RadiosityLightmaps {

	// options.directional: false leaves the lightmaps plain (the directional textures unread)
	constructor( parser, options = {} ) {

		this.parser = parser;
		this.useDirectional = options.directional !== false;
		this.name = 'MOZ_lightmap';
		this.applied = []; // { material, texture, texCoord, intensity, directional }
		this.directional = new Map(); // glTF material index -> makeDirectional's info

	}

	extendMaterialParams( materialIndex, params ) {

		const ext = this.parser.json.materials[ materialIndex ].extensions || {};
		const moz = ext.MOZ_lightmap;
		if ( ! moz ) return Promise.resolve();
		if ( typeof moz.index !== 'number' ) {

			return Promise.reject( new Error( `MOZ_lightmap on material ${materialIndex} has no texture index` ) );

		}

		const texCoord = moz.texCoord !== undefined ? moz.texCoord : 0;
		params.lightMapIntensity = moz.intensity !== undefined ? moz.intensity : 1.0;
		const record = { material: materialIndex, texture: moz.index, texCoord, intensity: params.lightMapIntensity,
			directional: ext[ L1 ] ? 'l1' : ext[ DOMINANT ] ? 'dominant' : null };
		this.applied.push( record );
		// the lightmap PNG is sRGB-encoded (8 bits keep the dark end): three decodes it when sampling
		const pending = [ this.parser.assignTexture( params, 'lightMap', { index: moz.index, texCoord }, SRGBColorSpace )
			.then( ( t ) => {

				if ( t ) t.channel = texCoord;
				return t;

			} ) ];
		const linear = ( index ) => this.parser.getDependency( 'texture', index );
		if ( ! this.useDirectional ) {

			record.directional = null;

		} else if ( ext[ L1 ] ) {

			const l1 = ext[ L1 ];
			pending.push( Promise.all( [ 'x', 'y', 'z' ].map( ( a ) => linear( l1[ a ].index ) ) )
				.then( ( textures ) => this.directional.set( materialIndex, { kind: 'l1', textures, range: l1.range } ) ) );

		} else if ( ext[ DOMINANT ] ) {

			pending.push( linear( ext[ DOMINANT ].index )
				.then( ( t ) => this.directional.set( materialIndex, { kind: 'dominant', textures: [ t ] } ) ) );

		}

		return Promise.all( pending );

	}

	afterRoot( gltf ) {

		gltf.scene.traverse( ( obj ) => {

			if ( ! obj.isMesh ) return;
			for ( const m of Array.isArray( obj.material ) ? obj.material : [ obj.material ] ) {

				const at = this.parser.associations.get( m );
				const info = at && this.directional.get( at.materials );
				if ( info ) makeDirectional( m, info );

			}

		} );

	}

}

// probes.json (and the probes.bin it names, beside it) -> { count, positions: Float32Array
// (3 per probe), sh: Float32Array (27 per probe: coefficient k, channel c at 3 k + c),
// inside: Uint8Array, manifest }
export async function loadProbes( url ) {

	const manifest = await ( await fetch( url ) ).json();
	const bin = await ( await fetch( new URL( manifest.binary.file, new URL( url, location.href ) ) ) ).arrayBuffer();
	const at = ( name ) => manifest.binary.layout.find( ( l ) => l.name === name ).byte_offset;
	const n = manifest.count;
	return {
		count: n,
		positions: new Float32Array( bin, at( 'positions' ), 3 * n ),
		sh: new Float32Array( bin, at( 'sh' ), 27 * n ),
		inside: new Uint8Array( bin, at( 'inside' ), n ),
		manifest,
	};

}

// A LightProbe holding the light at point (a Vector3 in the glTF scene's frame): the
// `nearest` probes not flagged inside, blended by inverse squared distance.
export function lightProbeAt( probes, point, nearest = 4, probe = new LightProbe() ) {

	const found = [];
	const p = new Vector3();
	for ( let i = 0; i < probes.count; i ++ ) {

		if ( probes.inside[ i ] ) continue;
		p.fromArray( probes.positions, 3 * i );
		found.push( [ p.distanceToSquared( point ), i ] );

	}

	found.sort( ( a, b ) => a[ 0 ] - b[ 0 ] );
	const near = found.slice( 0, nearest );
	const weights = near.map( ( [ d2 ] ) => 1 / ( d2 + 1e-12 ) );
	const total = weights.reduce( ( a, b ) => a + b, 0 );
	for ( let k = 0; k < 9; k ++ ) probe.sh.coefficients[ k ].set( 0, 0, 0 );
	near.forEach( ( [ , i ], j ) => {

		for ( let k = 0; k < 9; k ++ ) {

			const o = 27 * i + 3 * k;
			probe.sh.coefficients[ k ].x += weights[ j ] / total * probes.sh[ o ];
			probe.sh.coefficients[ k ].y += weights[ j ] / total * probes.sh[ o + 1 ];
			probe.sh.coefficients[ k ].z += weights[ j ] / total * probes.sh[ o + 2 ];

		}

	} );
	return probe;

}
