// GLTFLoader plugin for the MOZ_lightmap material extension:
//
//   materials[i].extensions.MOZ_lightmap = { index: <texture>, texCoord: 1, intensity: <float> }
//
// It loads textures[index] as `material.lightMap` on the UV set `texCoord`
// (three.js maps TEXCOORD_1 to the geometry attribute `uv1`, and a texture reads the set
// given by `texture.channel`) and sets `material.lightMapIntensity = intensity`.
//
// The texture is an 8-bit PNG of light / intensity, sRGB-encoded (Radiosity Baker's export:
// 8 bits in sRGB keep the dark end of the light), so it is tagged SRGBColorSpace: three.js
// decodes it to linear when sampling.

import { SRGBColorSpace } from 'three';

export const EXTENSION_NAME = 'MOZ_lightmap';

export class MozLightmapExtension {

	constructor( parser ) {

		this.parser = parser;
		this.name = EXTENSION_NAME;
		this.applied = []; // { material: index, texture: index, texCoord, intensity }

	}

	extendMaterialParams( materialIndex, materialParams ) {

		const materialDef = this.parser.json.materials[ materialIndex ];
		const ext = materialDef.extensions && materialDef.extensions[ EXTENSION_NAME ];
		if ( ! ext ) return Promise.resolve();

		if ( typeof ext.index !== 'number' ) {

			return Promise.reject( new Error( `${EXTENSION_NAME} on material ${materialIndex} has no texture index` ) );

		}

		const texCoord = ext.texCoord !== undefined ? ext.texCoord : 0;
		const intensity = ext.intensity !== undefined ? ext.intensity : 1.0;
		materialParams.lightMapIntensity = intensity;
		this.applied.push( { material: materialIndex, texture: ext.index, texCoord, intensity } );

		// assignTexture clones the texture and sets `texture.channel = texCoord` when texCoord > 0
		return this.parser.assignTexture( materialParams, 'lightMap', { index: ext.index, texCoord }, SRGBColorSpace )
			.then( ( texture ) => {

				if ( texture ) texture.channel = texCoord; // explicit, also for texCoord 0
				return texture;

			} );

	}

}
